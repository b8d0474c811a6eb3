"""A learner of a recipe with a replay buffer filled by a short random-action rollout (benchmarks and tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dct.agents.learner import make_learner
from dct.core.recipe import Recipe, load_recipe
from dct.data.leaders import training_profiles
from dct.loops.env import EpisodeSpec, VecPlatoonEnv

PAPER_RECIPE = Path(__file__).resolve().parents[1] / "recipes" / "paper" / "dct-marl.yaml"


def bench_recipe(path: Path = PAPER_RECIPE, algo: str | None = None, overrides: list[str] | None = None) -> Recipe:
    """The recipe on the numpy twin with the abstract channel (the learner's sizes do not depend on either)."""
    sets = ["sim.backend=numpy", "channel.model=abstract", "sim.background.per_km=0", *(overrides or [])]
    if algo:
        sets.append(f"algo.name={algo}")
    return load_recipe(path, sets)


def filled_learner(recipe: Recipe, transitions: int = 512, n_envs: int = 16):
    """make_learner(recipe, n_envs) after `transitions` random-action env steps stored in its buffer."""
    learner = make_learner(recipe, n_envs)
    pool = training_profiles(recipe.leader, recipe.platoon.dt_s, recipe.seed)
    env = VecPlatoonEnv(recipe, n_envs=n_envs, seed=recipe.seed)
    obs = env.reset([EpisodeSpec(profile=pool[e % len(pool)], offset=0) for e in range(n_envs)])
    while len(learner.buffer) < transitions:
        command, adjacency, extras = learner.random_act(obs)
        res = env.step(command, adjacency, next_specs=[EpisodeSpec(profile=pool[0], offset=0)] * n_envs)
        learner.store(extras, command, res.reward, res.final_obs, res.terminated)
        obs = res.obs
    assert np.isfinite(learner.buffer.data["own"][: len(learner.buffer)]).all()
    return learner
