"""The numpy act of evaluation (numpy_policy.py) against the torch reference, for every learning method."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch

from dct.agents.learner import make_learner
from dct.agents.numpy_policy import NumpyPolicy, logsigmoid, sigmoid
from dct.agents.policy import PolicyController
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.methods import LEARNING_ALGOS
from dct.platoon.features import nan_to_num
from tests.helpers import constant_leader, make_recipe

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TOL = 1e-5  # m/s²: float32 round-off of two summation orders, on commands of O(1)
LOSSY = {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 0.3},
                                           "delay": {"kind": "uniform", "low_ms": 10, "high_ms": 250}}}
VARIANTS = [(algo, {}) for algo in LEARNING_ALGOS] + [
    (algo, {"share_actor": False}) for algo in LEARNING_ALGOS
] + [("dct-marl", {"gate_fixes": True})]


def _learner(algo: str, n_envs: int, **algo_fields):
    recipe = make_recipe(algo={"name": algo, **algo_fields}, channel=LOSSY, platoon={"radar": True})
    learner = make_learner(recipe, n_envs)
    scorers = [m for m in (learner.actor.gate, learner.prior) if m is not None]
    with torch.no_grad():  # an untrained net scores every candidate about alike: spread the gate's logits
        for p in (p for m in scorers for p in m.parameters()):
            p.mul_(3.0)
    return recipe, learner


def _features(learner, n: int, seed: int) -> dict[str, np.ndarray]:
    f, rng = learner.features, np.random.default_rng(seed)
    a, k = learner.n_agents, f.n_candidates
    return {"own": rng.normal(size=(n, a, f.own_dim)).astype(np.float32),
            "nbr": rng.normal(size=(n, a, k, f.nbr_dim)).astype(np.float32),
            "mask": (rng.random((n, a, k)) < 0.6) & f.valid}


def _numba() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


# the numpy layers (the reference) and the numba kernels (numba_policy.py), where numba imports
PATHS = [False, pytest.param(True, marks=pytest.mark.skipif(not _numba(), reason="numba is not installed"))]


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize(("algo", "fields"), VARIANTS)
def test_numpy_policy_matches_torch_on_random_features(algo, fields, compiled):
    _, learner = _learner(algo, 1, **fields)
    fast = NumpyPolicy(learner, compiled=compiled)
    assert fast.compiled is compiled
    x = _features(learner, 512, seed=1)
    with torch.inference_mode():
        ref = learner.policy({k: torch.from_numpy(v) for k, v in x.items()}, explore=False)
    bias, selection = (None, None) if fast.gate is None else fast.gate(x["own"], x["nbr"], x["mask"])
    u, sel = fast.actor(x["own"], x["nbr"], x["mask"], bias, selection)
    assert u.dtype == np.float32 and sel.shape == ref.selection.shape
    np.testing.assert_allclose(u, ref.action.numpy(), rtol=0, atol=TOL)
    np.testing.assert_array_equal(sel, ref.selection.numpy())  # the gate's picks, exactly
    patterns = {tuple(row) for row in sel.reshape(-1, sel.shape[-1]).astype(int).tolist()}
    assert len(patterns) >= 3  # the gate really chose between candidates here


@pytest.mark.parametrize("compiled", PATHS)
@pytest.mark.parametrize(("algo", "fields"), VARIANTS)
def test_numpy_controller_matches_torch_act_on_env_observations(algo, fields, compiled):
    recipe, learner = _learner(algo, 3, **fields)
    fast = PolicyController(learner, 0)
    fast.fast = NumpyPolicy(learner, compiled=compiled)
    env = VecPlatoonEnv(recipe, n_envs=3)
    obs = env.reset([EpisodeSpec(constant_leader(12.0), 0) for _ in range(3)])
    adjacencies = set()
    for _ in range(60):
        u_ref, adj_ref, _ = learner.act(obs, explore=False)
        u, adj = fast.act(obs)
        assert u.dtype == u_ref.dtype and adj.dtype == adj_ref.dtype
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=TOL)
        np.testing.assert_array_equal(adj, adj_ref)
        adjacencies.add(adj.tobytes())
        explore, _, _ = learner.act(obs, explore=True)  # wander off the deterministic path: varied states
        obs = env.step(explore, adj).obs
    assert len(adjacencies) >= 2  # the lossy channel changes who is available: the topology moves


def test_torch_flag_keeps_the_reference_path():
    _, learner = _learner("dct-marl", 1)
    assert PolicyController(learner, 0, torch=True).fast is None
    assert isinstance(PolicyController(learner, 0).fast, NumpyPolicy)


def test_stable_sigmoids_match_torch_over_the_float32_range():
    x = np.concatenate([np.linspace(-100, 100, 2001), [-1e4, 1e4, 0.0]]).astype(np.float32)
    t = torch.from_numpy(x)
    with np.errstate(over="raise", invalid="raise", divide="raise"):  # no overflow on the way
        np.testing.assert_allclose(sigmoid(x), torch.sigmoid(t).numpy(), rtol=1e-6, atol=1e-30)
        np.testing.assert_allclose(logsigmoid(x), torch.nn.functional.logsigmoid(t).numpy(), rtol=1e-6, atol=1e-7)


def test_fast_nan_to_num_is_numpys_on_every_special_value():
    x = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 1.5, -1e300, 5e-324])
    np.testing.assert_array_equal(nan_to_num(x), np.nan_to_num(x))


def test_features_for_acting_are_the_training_features_without_the_critic_state():
    recipe, learner = _learner("dct-marl", 2)
    env = VecPlatoonEnv(recipe, n_envs=2)
    obs = env.reset([EpisodeSpec(constant_leader(12.0), 0) for _ in range(2)])
    for _ in range(5):
        obs = env.step(np.zeros((2, recipe.n_agents))).obs
    full, lean = learner.features(obs), learner.features(obs, with_true=False)
    for name in ("own", "nbr", "mask"):
        np.testing.assert_array_equal(getattr(lean, name), getattr(full, name))
    assert lean.true.shape == (2, recipe.n_agents, 0) and full.true.shape == (2, recipe.n_agents, 4)


FEATURE_SWITCHES = [
    {}, {"share_actor": False}, {"own_speed": False}, {"extrapolate_held": True}, {"max_neighbours": 2},
    {"residual": {"base": {"name": "path-cacc"}}},
]


@pytest.mark.skipif(not _numba(), reason="numba is not installed")
@pytest.mark.parametrize("algo", ["dct-marl", "leb-marl"])  # with the delay features and without
@pytest.mark.parametrize("fields", FEATURE_SWITCHES)
def test_compiled_features_are_the_numpy_features_bit_for_bit(algo, fields):
    from dct.agents.numba_policy import CompiledFeatures

    recipe, learner = _learner(algo, 3, **fields)
    compiled = CompiledFeatures(learner.features)
    env = VecPlatoonEnv(recipe, n_envs=3)
    obs = env.reset([EpisodeSpec(constant_leader(12.0 + 2 * e), 0) for e in range(3)])
    rng, usable = np.random.default_rng(0), 0
    for _ in range(40):
        ref = learner.features(obs, with_true=False)
        own, nbr, mask, base = compiled(obs)
        for name, value in (("own", own), ("nbr", nbr), ("mask", mask)):
            assert value.dtype == getattr(ref, name).dtype
            np.testing.assert_array_equal(value, getattr(ref, name), err_msg=name)
        assert (base is None) == (ref.base_mps2 is None)
        if base is not None:
            np.testing.assert_array_equal(base, ref.base_mps2)
        usable += int(mask.sum())
        obs = env.step(rng.uniform(-2.0, 2.0, (3, recipe.n_agents))).obs
    assert usable > 0  # the lossy channel delivered: the candidates' features were computed, not zeros


@pytest.mark.skipif(not _numba(), reason="numba is not installed")
@pytest.mark.parametrize("kernel", [None, "numpy", "numba"])
def test_the_compiled_act_is_the_default_where_numba_imports_whatever_the_sim_kernel(kernel):
    # sim.kernel promises the same env numbers either way: it must not switch the policy's arithmetic
    recipe, learner = _learner("dct-marl", 1)
    learner.recipe = recipe.model_copy(update={"sim": recipe.sim.model_copy(update={"kernel": kernel})})
    assert NumpyPolicy(learner).compiled is True


def test_without_numba_the_numpy_act_runs_its_layers(monkeypatch):
    _, learner = _learner("dct-marl", 1)
    for name in [m for m in sys.modules if m == "numba" or m.startswith("numba.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` raises ImportError
    monkeypatch.delitem(sys.modules, "dct.agents.numba_policy", raising=False)
    policy = PolicyController(learner, 0).fast
    assert policy.compiled is False and policy._features is None and policy.actor._compiled is None
    u, adjacency = policy(_observation(learner))
    assert u.shape == (1, learner.n_agents) and adjacency.shape == (1, learner.n_agents + 1, learner.n_agents + 1)


def _observation(learner):
    env = VecPlatoonEnv(learner.recipe, n_envs=1)
    return env.reset([EpisodeSpec(constant_leader(12.0), 0)])
