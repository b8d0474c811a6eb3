"""Residual policies (algo.residual): the learner's action corrects a classical controller's command."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dct.agents.learner import make_learner
from dct.agents.policy import PolicyController
from dct.controllers.cacc import PathCacc
from dct.core.errors import RecipeError
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.methods import LEARNING_ALGOS, PathCaccConfig
from tests.helpers import constant_leader, make_recipe

pytestmark = pytest.mark.usefixtures("one_torch_thread")

LOSSY = {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 0.3},
                                           "delay": {"kind": "uniform", "low_ms": 10, "high_ms": 250}}}
BASE = {"name": "path-cacc", "c1": 0.0}
BASE_CFG = PathCaccConfig(**BASE)


def _recipe(algo: str = "dct-marl", range_mps2: float = 0.5, **sections):
    return make_recipe(algo={"name": algo, "residual": {"base": BASE, "range_mps2": range_mps2}}, channel=LOSSY,
                       sim={"backend": "numpy", "envs": 2}, **sections)


def _driven(recipe, steps: int = 40):
    """An env whose platoons have driven `steps` steps under PATH CACC (gaps and V2V samples in play)."""
    env = VecPlatoonEnv(recipe, n_envs=2, seed=3)
    leader = constant_leader(12.0)
    obs = env.reset([EpisodeSpec(leader, 0), EpisodeSpec(leader, 0)])
    cacc = PathCacc(recipe.algo.residual.base, recipe.platoon)
    for k in range(steps):
        command, adjacency = cacc.act(obs)
        obs = env.step(command + 0.8 * np.sin(0.3 * k), adjacency).obs  # off the base's own trajectory
    return env, obs


def _zero_head(learner) -> None:
    with torch.no_grad():
        learner.actor.head.weight.zero_()
        learner.actor.head.bias.zero_()


@pytest.mark.parametrize("algo", LEARNING_ALGOS)
def test_a_zero_correction_drives_the_base_controller(algo):
    recipe = _recipe(algo)
    learner = make_learner(recipe, 2)
    _, obs = _driven(recipe)
    _zero_head(learner)
    base = np.clip(PathCacc(recipe.algo.residual.base, recipe.platoon).act(obs)[0], -3.0, 3.0)
    assert np.abs(base).max() > 0.05  # the base really commands something here
    command, _, extras = learner.act(obs, explore=False)
    np.testing.assert_allclose(command, base, atol=1e-12)
    np.testing.assert_allclose(extras["base"], base, atol=1e-12)
    fast, _ = PolicyController(learner, 0).act(obs)  # the numpy act of evaluation adds the base too
    np.testing.assert_allclose(fast, base, atol=1e-12)


def test_the_correction_is_bounded_by_the_range_and_the_base_is_a_feature():
    recipe = _recipe(range_mps2=0.5)
    learner = make_learner(recipe, 2)
    plain = make_learner(make_recipe(algo={"name": "dct-marl"}, channel=LOSSY, sim={"backend": "numpy", "envs": 2}), 2)
    assert learner.features.own_dim == plain.features.own_dim + 1
    _, obs = _driven(recipe)
    with torch.no_grad():
        learner.actor.head.bias.fill_(50.0)  # saturate the tanh: the largest correction
    command, _, extras = learner.act(obs, explore=False)
    np.testing.assert_allclose(command - extras["base"], 0.5, atol=1e-5)
    u, _, extras = learner.random_act(obs)
    correction = u - extras["base"]
    assert np.all(np.abs(correction) <= 0.5) and correction.std() > 0.05
    feats = learner.features(obs)
    col = learner.features.core_dim - 1  # the base command, scaled by accel_max
    np.testing.assert_allclose(feats.own[..., col], extras["base"] / 3.0, atol=1e-6)


def test_store_keeps_the_correction_not_the_command():
    recipe = _recipe(range_mps2=0.5)
    learner = make_learner(recipe, 2)
    env, obs = _driven(recipe)
    command, adjacency, extras = learner.act(obs, explore=True)
    result = env.step(command, adjacency)
    # an executed command the filter cut far below the base is stored as the range's lower end
    executed = command.copy()
    executed[0, 0] = extras["base"][0, 0] - 2.0
    learner.store(extras, executed, result.reward, result.final_obs, result.terminated)
    stored = learner.buffer.data["action"][: len(learner.buffer)]  # the two envs' transitions, in order
    np.testing.assert_allclose(stored, np.clip(executed - extras["base"], -0.5, 0.5), atol=1e-6)
    assert stored[0, 0] == pytest.approx(-0.5)  # the cut, bounded to the range
    assert np.abs(stored[1:]).max() < 0.5  # elsewhere the policy's own correction


def test_a_learning_base_is_refused():
    with pytest.raises(RecipeError, match="residual.base"):
        make_recipe(algo={"name": "dct-marl", "residual": {"base": {"name": "dec-marl"}}})
    with pytest.raises(RecipeError, match="range_mps2"):
        make_recipe(algo={"name": "dct-marl", "residual": {"base": BASE, "range_mps2": 0}})


def test_lqr_cacc_is_a_base_a_residual_policy_drives_exactly():
    """The regimes sweep's dct-marl-residual-lqr: with a zero correction the policy is lqr-cacc, in the
    learner's act and in the numpy act of evaluation alike."""
    from dct.controllers.lqr import LqrCacc

    recipe = make_recipe(algo={"name": "dct-marl", "residual": {"base": {"name": "lqr-cacc"}, "range_mps2": 1.0}},
                         channel=LOSSY, sim={"backend": "numpy", "envs": 2}, platoon={"radar": True})  # fmt: skip
    learner = make_learner(recipe, 2)
    _, obs = _driven(_recipe(platoon={"radar": True}))
    _zero_head(learner)
    base = np.clip(LqrCacc(recipe.algo.residual.base, recipe.platoon).act(obs)[0], -3.0, 3.0)
    assert np.abs(base - np.clip(PathCacc(BASE_CFG, recipe.platoon).act(obs)[0], -3.0, 3.0)).max() > 1e-3
    command, _, extras = learner.act(obs, explore=False)
    np.testing.assert_allclose(command, base, atol=1e-12)
    np.testing.assert_allclose(PolicyController(learner, 0).act(obs)[0], base, atol=1e-12)
