"""The Learner interface the training loop and the eval wrapper call, and the factory over recipe.algo.name."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from dct.core.errors import RecipeError
from dct.core.recipe import Recipe
from dct.methods import LEARNING_ALGOS, method
from dct.platoon.observe import Observation


class Learner(Protocol):
    """Stacked tensors inside, numpy at the boundary; one instance drives every agent of E platoons."""

    def act(self, obs: Observation, explore: bool) -> tuple[np.ndarray, np.ndarray, dict]:
        """Commands (E, N-1) m/s², adjacency (E, N, N) int8 [sender][receiver], extras for `store`."""

    def random_act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, dict]:
        """Warm-up: uniform commands, the topology rule still decides (and logs) the partners."""

    def store(
        self, extras: dict, commands: np.ndarray, reward: np.ndarray, next_obs: Observation, terminated: np.ndarray
    ) -> None:
        """Append E transitions; next_obs is StepResult.final_obs, terminated (E,) stops the bootstrap."""

    def ready(self) -> bool:
        """The buffer holds at least one batch."""

    def update(self) -> dict[str, float]:
        """One gradient step of every net on its schedule; losses, alpha, prior_accuracy, grad_<net>."""

    def set_lr_scale(self, scale: float) -> None:
        """Every learning rate becomes scale x the recipe's (train.lr_final_fraction's schedule)."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, sd: dict) -> None: ...

    def reset_envs(self, env_mask: np.ndarray) -> None: ...

    def acting_modules(self) -> dict:
        """name -> torch module of every net `act(obs, explore=False)` reads (a shipped policy's weights)."""


def make_learner(recipe: Recipe, n_envs: int) -> Learner:
    """The learning method the recipe names, built with its registry flags."""
    m = method(recipe.algo.name)
    if not m.learns:
        raise RecipeError(f"algo.name: {m.name!r} is not a learning method ({', '.join(LEARNING_ALGOS)})")
    return m.build()(recipe, n_envs)
