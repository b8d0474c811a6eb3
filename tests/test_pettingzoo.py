"""The PettingZoo ParallelEnv face passes pettingzoo's API test and agrees with the vector env."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from dct.interop.pettingzoo import PlatoonParallelEnv
from tests.helpers import make_recipe


@pytest.mark.parametrize("algo", ["dct-marl", "leb-marl"])
def test_parallel_api_test_passes(algo):
    env = PlatoonParallelEnv(make_recipe(algo={"name": algo}, leader={"window_steps": 50}))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test only warns about missing/extra agent keys
        parallel_api_test(env, num_cycles=200)


def test_observations_fit_the_space_and_rewards_come_per_agent():
    env = PlatoonParallelEnv(make_recipe(algo={"name": "dct-marl"}, leader={"window_steps": 30}))
    obs, infos = env.reset(seed=3)
    assert env.agents == ["cav_1", "cav_2", "cav_3", "cav_4", "cav_5"]
    space = env.observation_space("cav_1")
    assert all(space.contains(o) for o in obs.values())
    # leader + 4 others are candidates of cav_1 and all are fresh on the ideal channel: mask all ones
    assert np.all(obs["cav_1"][-5:] == 1.0)
    steps = 0
    while env.agents:
        obs, rew, term, trunc, _ = env.step({a: np.zeros(1, dtype=np.float32) for a in env.agents})
        steps += 1
        assert set(rew) == set(term) == set(obs)
        assert all(r <= 0.0 for r in rew.values())
    assert steps == 30 and all(trunc.values())
    # the same seed replays the same episode
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first["cav_3"], again["cav_3"])


def test_make_env_overrides_state_and_render():
    import dct
    from dct.core.errors import RecipeError
    from dct.platoon.features import SPACING_SCALE_M

    env = dct.make_env("recipes/quickstart.yaml", ["leader.window_steps=25", "platoon.n_vehicles=4"],
                       render_mode="ansi")
    assert env.recipe.leader.window_steps == 25 and env.possible_agents == ["cav_1", "cav_2", "cav_3"]
    same = dct.make_env(env.recipe, {"leader.window_steps": 25})
    assert same.recipe == env.recipe
    env.reset(seed=1)
    env.step({a: np.full(1, 2.0, dtype=np.float32) for a in env.agents})
    state = env.state()
    assert env.state_space.contains(state) and state.shape == (3 * (env.features.core_dim + 4),)
    # per agent: own features, then its true spacing error (gap - desired gap) / scale first
    obs = env._last_obs
    p = env.recipe.platoon
    gap = obs.position_m[0, 1] - obs.position_m[0, 2] - p.length_m
    desired = p.standstill_m + p.headway_s * obs.speed_mps[0, 2]
    per_agent = state.reshape(3, -1)
    assert per_agent[1, env.features.core_dim] == pytest.approx((gap - desired) / SPACING_SCALE_M, abs=1e-5)
    line = env.render()
    assert line.startswith("t=") and "gap m:" in line and line.count("\n") == 0
    assert env.metadata["render_modes"] == ["ansi"]
    with pytest.raises(RecipeError, match="render_mode"):
        dct.make_env(env.recipe, render_mode="human")
    with pytest.raises(RecipeError, match="window_steps"):
        dct.make_env("recipes/quickstart.yaml", {"leader.window_steps": -3})


def test_supersuit_vector_env_drives_the_platoon():
    supersuit = pytest.importorskip("supersuit")  # dev extra
    import dct

    env = dct.make_env("recipes/quickstart.yaml", {"leader.window_steps": 20})
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)
    vec = supersuit.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="gymnasium")
    assert vec.num_envs == 2 * 5  # two platoon copies x five agents
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (10, env.observation_space("cav_1").shape[0])
    ended = []
    for _ in range(40):
        obs, rew, term, trunc, _ = vec.step(np.zeros((10, 1), dtype=np.float32))
        assert np.isfinite(obs).all() and (rew <= 0).all()
        ended.append(bool((term | trunc).all()))
    assert ended.count(True) == 2 and ended[19] and ended[39]  # every agent ends together, then auto-reset


def test_infos_hold_each_agents_cost_jerk_ages_drops_and_fallback():
    """Over a lossy episode the infos agree with the step arrays: the s_i terms average to the
    episode's S_i (eq. 18), jerk is the acceleration's change over dt, ages and drops are the
    agent's column of the logged matrices, and fallback marks a stale or missing predecessor sample."""
    from dct.analysis.metrics import string_stability

    recipe = make_recipe(algo={"name": "dct-marl"}, leader={"window_steps": 60},
                         channel={"impair": {"loss": {"kind": "bernoulli", "p": 0.6}}})
    env = PlatoonParallelEnv(recipe)
    _, infos = env.reset(seed=1)
    assert infos == {a: {} for a in env.agents}
    arrays, steps = [], []
    inner = env._env
    real_step = inner.step

    def recording_step(commands):
        res = real_step(commands)
        arrays.append(res.arrays)
        return res

    inner.step = recording_step
    accel0 = env._last_accel.copy()
    while env.agents:
        *_, infos = env.step({a: np.zeros(1, dtype=np.float32) for a in env.agents})
        steps.append(infos)
    n = recipe.platoon.n_vehicles
    assert len(steps) == 60 and all(set(info) == set(env.possible_agents) for info in steps)
    assert set(steps[0]["cav_1"]) == {"s_i", "jerk_mps3", "held_age_ms", "dropped_from", "drops", "fallback"}
    error = np.stack([a.spacing_error_m[0] for a in arrays])
    speed = np.stack([a.speed_mps[0] for a in arrays])
    accel = np.stack([accel0, *[a.accel_mps2[0] for a in arrays]])
    s_i = np.array([[info[f"cav_{i}"]["s_i"] for i in range(1, n)] for info in steps])
    np.testing.assert_allclose(s_i.mean(axis=0), string_stability(error, speed), rtol=1e-12)
    jerk = np.array([[info[f"cav_{i}"]["jerk_mps3"] for i in range(1, n)] for info in steps])
    np.testing.assert_allclose(jerk, np.diff(accel, axis=0)[:, 1:] / recipe.platoon.dt_s, rtol=1e-12)
    fallbacks = drops = 0
    for info, a in zip(steps, arrays, strict=True):
        for i in range(1, n):
            mine = info[f"cav_{i}"]
            np.testing.assert_array_equal(mine["held_age_ms"], a.delay_ms[0][:, i])
            np.testing.assert_array_equal(mine["dropped_from"], a.dropped[0][:, i])
            assert mine["drops"] == int(a.dropped[0][:, i].sum())
            age = a.delay_ms[0][i - 1, i]
            assert mine["fallback"] == bool(np.isnan(age) or age > recipe.channel.max_age_ms)
            fallbacks += mine["fallback"]
            drops += mine["drops"]
    assert drops > 0 and 0 < fallbacks < 60 * (n - 1), "the lossy channel must both hold and lose samples"
