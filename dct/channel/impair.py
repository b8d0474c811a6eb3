"""Scenario impairments: extra loss (Bernoulli / Gilbert-Elliott) and extra delay on top of any channel."""

from __future__ import annotations

import numpy as np

from dct.channel.abstract import LossProcess, off_diagonal, sample_delay_ms
from dct.channel.base import Background, Channel, Transmission
from dct.core.recipe import ImpairConfig


def impair_active(cfg: ImpairConfig) -> bool:
    """True when the impairment changes anything (some loss or delay kind is not 'none')."""
    return cfg.loss.kind != "none" or cfg.delay.kind != "none"


class ImpairedChannel:
    """A base channel whose packets additionally get lost and delayed by the configured processes.

    A packet arrives only if the base channel and the impairment both let it through; its delay is
    the base delay plus the extra delay. The base keeps its own random stream (split off at reset),
    so adding an impairment does not change the base channel's draws.
    """

    def __init__(self, base: Channel, cfg: ImpairConfig):
        self.base = base
        self.cfg = cfg
        self._loss = LossProcess(cfg.loss)

    def reset(self, n_envs: int, n_vehicles: int, rng: np.random.Generator) -> None:
        base_rng, self._rng = rng.spawn(2)
        self.base.reset(n_envs, n_vehicles, base_rng)
        self._shape = (n_envs, n_vehicles, n_vehicles)
        self._links = off_diagonal(n_envs, n_vehicles)
        self._loss.reset(n_envs, n_vehicles, self._rng)

    def transmit(
        self, step: int, position_m: np.ndarray, background: Background | None = None
    ) -> Transmission:
        tx = self.base.transmit(step, position_m, background)
        lost = self._loss.sample(self._rng, step)
        extra_ms = np.where(self._links, sample_delay_ms(self.cfg.delay, self._shape, self._rng), 0.0)
        delivered = tx.delivered & ~lost
        delay_ms = np.where(delivered, tx.delay_ms + extra_ms, np.nan)
        return Transmission(delivered=delivered, delay_ms=delay_ms, sinr_db=tx.sinr_db)
