"""A trained learner as a Controller: deterministic actions, the gate's own topology as adjacency."""

from __future__ import annotations

import numpy as np

from dct.platoon.observe import Observation


class PolicyController:
    """Wraps a Learner for evaluation: no exploration, the gate's own topology as adjacency."""

    def __init__(self, learner, step: int):
        self.learner, self.checkpoint_step = learner, step

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        self.learner.reset_envs(np.ones(n_envs, dtype=bool) if env_mask is None else env_mask)

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        command, adjacency, _ = self.learner.act(obs, explore=False)
        return command, adjacency

