"""A trained run's policy as a Controller: its checkpoint from the log, deterministic actions."""

from __future__ import annotations

import numpy as np

from dct.platoon.observe import Observation
from dct.recipe import Recipe
from dct.record.checkpoint import load_checkpoint


class PolicyController:
    """Wraps a Learner for evaluation: no exploration, the gate's own topology as adjacency."""

    def __init__(self, learner, step: int):
        self.learner, self.checkpoint_step = learner, step

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        self.learner.reset_envs(np.ones(n_envs, dtype=bool) if env_mask is None else env_mask)

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        command, adjacency, _ = self.learner.act(obs, explore=False)
        return command, adjacency


def load_policy_controller(run, recipe: Recipe, checkpoint: int | None = None) -> PolicyController:
    """The policy of a train run (a registry Run) at `checkpoint` (default: the last), for E eval profiles."""
    from dct.agents.learner import make_learner

    step, ckpt = load_checkpoint(run, checkpoint)
    n_envs = len(recipe.eval.profiles)
    learner = make_learner(recipe, n_envs)
    learner.load_state_dict(ckpt["learner"])
    return PolicyController(learner, step)
