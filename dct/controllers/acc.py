"""ACC: local (radar) sensing of the predecessor only, u = k_p (gap - d0 - h v) + k_v (v_{i-1} - v_i)."""

from __future__ import annotations

import numpy as np

from dct.core.recipe import AccConfig, PlatoonConfig
from dct.platoon.dynamics import desired_gap_m
from dct.platoon.observe import Observation


def acc_law(obs: Observation, gains: AccConfig, platoon: PlatoonConfig) -> np.ndarray:
    """The ACC command of every follower, (E, N-1); also the fallback of the CACC controllers."""
    speed = obs.speed_mps[:, 1:]
    spacing = obs.radar_gap_m[:, 1:] - desired_gap_m(speed, platoon)
    return gains.kp * spacing + gains.kv * obs.radar_rel_speed_mps[:, 1:]


class Acc:
    """Adaptive cruise control: needs no V2V at all (its adjacency is empty)."""

    def __init__(self, cfg: AccConfig, platoon: PlatoonConfig):
        self.cfg, self.platoon = cfg, platoon

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        pass

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        e, n = obs.n_envs, obs.n_vehicles
        return acc_law(obs, self.cfg, self.platoon), np.zeros((e, n, n), dtype=np.int8)
