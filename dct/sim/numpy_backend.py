"""Batched numpy twin of the SUMO backend: Euler position update with the new speed, gap <= 0 collisions."""

from __future__ import annotations

import numpy as np

from dct.core.recipe import PlatoonConfig
from dct.platoon.dynamics import collided, gaps_m
from dct.sim.base import Background


class NumpySimulator:
    """E platoons advanced as stacked arrays; the reference the SUMO backend is checked against."""

    def __init__(self, platoon: PlatoonConfig, n_envs: int, kernel: str = "numpy"):
        self.cfg = platoon
        self.position_m = np.zeros((n_envs, platoon.n_vehicles))
        self._kernels = None  # kernel numpy: the reference step; numba: dct.platoon.numba_kernels
        if kernel == "numba":
            from dct.platoon import numba_kernels  # numba is optional: imported only when this kernel runs

            self._kernels = numba_kernels
            self._dt_s, self._length_m = float(platoon.dt_s), float(platoon.length_m)

    def reset(self, env_mask: np.ndarray, position_m: np.ndarray, speed_mps: np.ndarray) -> None:
        self.position_m[env_mask] = position_m[env_mask]

    def step(self, speed_next_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._kernels is not None:  # the same positions and collisions in one compiled call
            self.position_m, hit = self._kernels.advance_positions(
                self.position_m, speed_next_mps, self._dt_s, self._length_m)
            return self.position_m.copy(), hit
        self.position_m = self.position_m + self.cfg.dt_s * speed_next_mps
        return self.position_m.copy(), collided(gaps_m(self.position_m, self.cfg))

    def background(self) -> Background | None:
        return None

    def close(self) -> None:
        pass
