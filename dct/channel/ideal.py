"""Ideal channel: every packet arrives at once (no loss, zero delay)."""

from __future__ import annotations

import numpy as np

from dct.channel.base import Background, Transmission


class IdealChannel:
    """Everything delivered with delay 0; the baseline of every comparison."""

    def reset(self, n_envs: int, n_vehicles: int, rng: np.random.Generator) -> None:
        shape = (n_envs, n_vehicles, n_vehicles)
        # One shared read-only result: the ideal channel has no per-step state.
        delivered = np.ones(shape, dtype=bool)
        delay_ms = np.zeros(shape)
        delivered.flags.writeable = False
        delay_ms.flags.writeable = False
        self._tx = Transmission(delivered=delivered, delay_ms=delay_ms)

    def transmit(
        self, step: int, position_m: np.ndarray, background: Background | None = None
    ) -> Transmission:
        return self._tx
