"""Batched numpy twin of the SUMO backend: Euler position update with the new speed, gap <= 0 collisions."""

from __future__ import annotations

import numpy as np

from dct.core.recipe import PlatoonConfig
from dct.platoon.dynamics import collided, gaps_m
from dct.sim.base import Background


class NumpySimulator:
    """E platoons advanced as stacked arrays; the reference the SUMO backend is checked against."""

    def __init__(self, platoon: PlatoonConfig, n_envs: int):
        self.cfg = platoon
        self.position_m = np.zeros((n_envs, platoon.n_vehicles))

    def reset(self, env_mask: np.ndarray, position_m: np.ndarray, speed_mps: np.ndarray) -> None:
        self.position_m[env_mask] = position_m[env_mask]

    def step(self, speed_next_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.position_m = self.position_m + self.cfg.dt_s * speed_next_mps
        return self.position_m.copy(), collided(gaps_m(self.position_m, self.cfg))

    def background(self) -> Background | None:
        return None

    def close(self) -> None:
        pass
