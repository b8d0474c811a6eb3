"""A trained learner as a Controller: deterministic actions, the gate's own topology as adjacency."""

from __future__ import annotations

import numpy as np

from dct.agents.numpy_policy import NumpyPolicy
from dct.platoon.observe import Observation


class PolicyController:
    """Wraps a Learner for evaluation: no exploration, the gate's own topology as adjacency.

    By default act() runs the numpy copy of the policy (numpy_policy.py), exported from the learner's
    weights here: load the checkpoint first. torch=True keeps learner.act(explore=False), the reference.
    """

    def __init__(self, learner, step: int, *, torch: bool = False):
        self.learner, self.checkpoint_step = learner, step
        self.fast = None if torch else NumpyPolicy(learner)

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        self.learner.reset_envs(np.ones(n_envs, dtype=bool) if env_mask is None else env_mask)

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        if self.fast is not None:
            return self.fast(obs)
        command, adjacency, _ = self.learner.act(obs, explore=False)
        return command, adjacency
