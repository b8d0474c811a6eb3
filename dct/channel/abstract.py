"""Statistical channel: per-packet loss (Bernoulli or Gilbert-Elliott) and delay (ms), no geometry."""

from __future__ import annotations

import numpy as np

from dct.channel.base import Background, Transmission
from dct.core.recipe import AbstractChannelConfig, DelayConfig, LossConfig


def off_diagonal(n_envs: int, n_vehicles: int) -> np.ndarray:
    """(E, N, N) bool, True off the diagonal: the links that can lose or delay a packet."""
    return np.broadcast_to(~np.eye(n_vehicles, dtype=bool), (n_envs, n_vehicles, n_vehicles))


def sample_delay_ms(cfg: DelayConfig, shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """One delay per packet, ms, drawn from the configured distribution (zeros for kind 'none')."""
    if cfg.kind == "none":
        return np.zeros(shape)
    if cfg.kind == "constant":
        return np.full(shape, float(cfg.ms))
    if cfg.kind == "uniform":
        return rng.uniform(cfg.low_ms, cfg.high_ms, size=shape)
    if cfg.kind == "exponential":
        return rng.exponential(cfg.mean_ms, size=shape) if cfg.mean_ms > 0 else np.zeros(shape)
    raise ValueError(f"unknown delay kind {cfg.kind!r}")  # unreachable: the recipe validates kind


class LossProcess:
    """Packet loss per directed link: Bernoulli(p), or a Gilbert-Elliott chain per link stepped once per call.

    The Gilbert-Elliott state starts in its stationary distribution so the loss rate does not drift
    during an episode; the loss of a packet is drawn from the state the link is in when it is sent,
    then the chain advances.
    """

    def __init__(self, cfg: LossConfig):
        self.cfg = cfg
        self._bad: np.ndarray | None = None  # (E, N, N) bool, Gilbert-Elliott only

    def reset(self, n_envs: int, n_vehicles: int, rng: np.random.Generator) -> None:
        self._shape = (n_envs, n_vehicles, n_vehicles)
        self._links = off_diagonal(n_envs, n_vehicles)
        if self.cfg.kind == "gilbert-elliott":
            self._bad = rng.random(self._shape) < self.stationary_bad_probability(self.cfg)

    @staticmethod
    def stationary_bad_probability(cfg: LossConfig) -> float:
        """Long-run share of steps a Gilbert-Elliott link spends in the bad state."""
        total = cfg.p_good_to_bad + cfg.p_bad_to_good
        return cfg.p_good_to_bad / total if total > 0 else 0.0

    def sample(self, rng: np.random.Generator, step: int = 0) -> np.ndarray:
        """(E, N, N) bool: True where this step's packet is lost (never on the diagonal)."""
        cfg = self.cfg
        if cfg.kind == "none":
            return np.zeros(self._shape, dtype=bool)
        if cfg.kind == "outage":  # deterministic: draws nothing, so other streams are unchanged
            dark = cfg.outage_from_step <= step < cfg.outage_from_step + cfg.outage_steps
            return np.full(self._shape, dark) & self._links
        u = rng.random(self._shape)
        if cfg.kind == "bernoulli":
            lost = u < cfg.p
        else:
            assert self._bad is not None, "reset() first"
            lost = u < np.where(self._bad, cfg.loss_bad, cfg.loss_good)
            flip = rng.random(self._shape) < np.where(self._bad, cfg.p_bad_to_good, cfg.p_good_to_bad)
            self._bad = self._bad ^ flip
        return lost & self._links


class AbstractChannel:
    """Loss and delay drawn per packet and directed link, independent of positions.

    Under the numba kernel, Bernoulli and Gilbert-Elliott loss combine their draws in one compiled call
    (numba_kernels.lossy_links): the same draws from the same stream in the same order, the same numbers.
    """

    def __init__(self, cfg: AbstractChannelConfig, kernel: str = "numpy"):
        self.cfg = cfg
        self._loss = LossProcess(cfg.loss)
        self._kernels = None  # kernel numpy, or a loss kind with nothing to compile: the reference transmit
        if kernel == "numba" and cfg.loss.kind in ("bernoulli", "gilbert-elliott"):
            from dct.channel import numba_kernels  # numba is optional: imported only when this kernel runs

            self._kernels = numba_kernels
            loss = cfg.loss
            ge = loss.kind == "gilbert-elliott"
            # Bernoulli(p) is the good state's loss of a chain that never leaves it
            self._loss_args = (ge, float(loss.loss_good if ge else loss.p), float(loss.loss_bad),
                               float(loss.p_bad_to_good), float(loss.p_good_to_bad))

    def reset(self, n_envs: int, n_vehicles: int, rng: np.random.Generator) -> None:
        self._rng = rng
        self._shape = (n_envs, n_vehicles, n_vehicles)
        self._links = off_diagonal(n_envs, n_vehicles)
        self._loss.reset(n_envs, n_vehicles, rng)

    def transmit(
        self, step: int, position_m: np.ndarray, background: Background | None = None
    ) -> Transmission:
        if self._kernels is not None:
            return self._transmit_numba()
        lost = self._loss.sample(self._rng, step)
        delay_ms = np.where(self._links, sample_delay_ms(self.cfg.delay, self._shape, self._rng), 0.0)
        delay_ms[lost] = np.nan
        return Transmission(delivered=~lost, delay_ms=delay_ms)

    def _transmit_numba(self) -> Transmission:
        """transmit's draws as LossProcess.sample and sample_delay_ms make them, combined compiled."""
        loss, rng = self._loss, self._rng
        u_loss = rng.random(self._shape)
        if loss.cfg.kind == "gilbert-elliott":
            u_flip, bad = rng.random(self._shape), loss._bad
        else:  # not read: a Bernoulli link has no state
            u_flip, bad = np.zeros(self._shape), np.zeros(self._shape, dtype=bool)
        delay_draw_ms = sample_delay_ms(self.cfg.delay, self._shape, rng)
        delivered, delay_ms, bad_next = self._kernels.lossy_links(u_loss, u_flip, bad, delay_draw_ms, *self._loss_args)
        if loss.cfg.kind == "gilbert-elliott":
            loss._bad = bad_next
        return Transmission(delivered=delivered, delay_ms=delay_ms)
