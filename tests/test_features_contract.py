"""One features contract: every face of a policy feeds it the same inputs and gets the same action.

`dct.platoon.features.features_for(recipe)` is the only place a recipe becomes its FeatureBuilder. The
PettingZoo face once built its own (agent_id always on; own_speed, extrapolate_held and a residual's base
left out), so a policy trained by `dct train` saw other inputs behind `dct.make_env`.
On that code (main at 2117756, before the contract) `test_pettingzoo_equals_learner` fails for every
learning method with the switches it ignored (cav_i's observation has 45 columns against the learner's
40; LEB-MARL 34 against 29) and for the shipped paper-dct-s0 policy (43 columns on both sides, but its
speed where the learner has the base command, and stale samples where it has extrapolated ones); it
passes there only for the paper's default switches, the case kept here as the common one.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from dct.agents.learner import make_learner
from dct.agents.policy import PolicyController
from dct.interop.pettingzoo import PlatoonParallelEnv
from dct.loops.env import VecPlatoonEnv
from dct.methods import LEARNING_ALGOS
from dct.policies.catalog import find_policy
from dct.policies.load import policy_recipe
from tests.helpers import make_recipe

ROOT = Path(__file__).resolve().parents[1]
STEPS = 15
# a lossy, delayed channel, so that held samples have ages and extrapolation changes the features
DELAYED_CHANNEL = {"model": "abstract", "max_age_ms": 500,
                   "abstract": {"loss": {"kind": "bernoulli", "p": 0.2}, "delay": {"kind": "uniform", "low_ms": 10, "high_ms": 150}}}
RESIDUAL = {"base": {"name": "path-cacc"}, "range_mps2": 1.0}


def _variant_recipe(algo: str, **switches):
    return make_recipe(algo={"name": algo, **switches}, channel=DELAYED_CHANNEL, platoon={"radar": True},
                       leader={"window_steps": 40})


# every learning method with the switches the old face ignored, and once with the paper's defaults
CASES = [(a, {"own_speed": False, "extrapolate_held": True, "residual": RESIDUAL, "share_actor": False})
         for a in LEARNING_ALGOS] + [("dct-marl", {})]


def _recipes():
    for algo, switches in CASES:
        yield pytest.param(lambda a=algo, s=switches: (_variant_recipe(a, **s), None), id=f"{algo}-{'-'.join(switches) or 'paper'}")
    yield pytest.param(lambda: _shipped("paper-dct-s0"), id="shipped-paper-dct-s0")


def _shipped(name: str):
    from dct.policies.load import load_shipped_controller

    policy = find_policy(name)
    # the numpy twin: features do not depend on the backend, and libsumo runs one simulation per process
    recipe = policy_recipe(policy, overrides=["leader.window_steps=40", "sim.backend=numpy"])[0]
    return recipe, load_shipped_controller(policy, recipe)


def _pettingzoo_command(env: PlatoonParallelEnv, controller: PolicyController, observations, infos) -> dict:
    """The policy acting on PettingZoo's flat observations alone (split back into own / nbr / mask),
    plus the base command the face reports for a residual policy."""
    fast = controller.fast
    flat = np.stack([observations[a] for a in env.possible_agents])[None]
    own, nbr, mask = env.features.split(flat)
    bias, selection = (None, None) if fast.gate is None else fast.gate(own, nbr, mask)
    command = fast.actor(own, nbr, mask, bias, selection)[0].astype(np.float64)[0]
    base = np.array([infos[a].get("base_mps2", 0.0) for a in env.possible_agents])
    return {a: np.array([command[k] + base[k]]) for k, a in enumerate(env.possible_agents)}


@pytest.mark.parametrize("make", list(_recipes()))
def test_pettingzoo_equals_learner(make):
    """Same seed, same leader window: at every step the PettingZoo observation equals the learner's
    features element for element, and the policy's command through PettingZoo equals the eval path's
    (PolicyController on the vector env's observation, as `dct eval` runs it)."""
    recipe, controller = make()
    if controller is None:  # an untrained learner: its initial weights act
        controller = PolicyController(make_learner(recipe, 1), 0)
    learner_features = controller.learner.features
    env = PlatoonParallelEnv(recipe)
    drawn = []
    draw = env._spec
    env._spec = lambda: drawn.append(draw()) or drawn[-1]  # the episode PettingZoo draws, for the eval side
    observations, infos = env.reset(seed=11)
    assert env.observation_space("cav_1").shape == (learner_features.flatten(learner_features(env._last_obs)).shape[-1],)

    eval_env = VecPlatoonEnv(recipe, n_envs=1, seed=11)
    obs = eval_env.reset(drawn)
    controller.reset(1, recipe.platoon.n_vehicles)
    for _ in range(STEPS):
        expected = learner_features.flatten(learner_features(obs, with_true=False))[0]
        got = np.stack([observations[a] for a in env.possible_agents])
        np.testing.assert_array_equal(got, expected)
        command, _ = controller.act(obs)
        through_pz = _pettingzoo_command(env, controller, observations, infos)
        np.testing.assert_array_equal(np.array([through_pz[a][0] for a in env.possible_agents]), command[0])
        observations, _, _, _, infos = env.step(through_pz)
        obs = eval_env.step(command).obs
    env.close()
    eval_env.close()


def test_only_the_contract_constructs_a_feature_builder():
    """No module but dct/platoon/features.py calls FeatureBuilder(...): a second builder is a second contract."""
    offenders = []
    for path in sorted((ROOT / "dct").rglob("*.py")):
        if path == ROOT / "dct" / "platoon" / "features.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
                if name == "FeatureBuilder":
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert offenders == []
