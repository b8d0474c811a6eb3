"""The vector env: timing of the channel, autoreset, logged arrays, determinism."""

import hashlib

import numpy as np
import pytest

from dct.controllers.factory import make_controller
from dct.data.leaders import resolve_profile
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from tests.helpers import constant_leader, make_recipe

NGSIM = resolve_profile("i80_0400_veh368", make_recipe().leader, 0.1)


def _delay_recipe(ms):
    return make_recipe(channel={"model": "abstract", "abstract": {
        "loss": {"kind": "none"}, "delay": {"kind": "constant", "ms": ms}}})


def test_ideal_channel_gives_fresh_samples_and_constant_delay_ages_by_whole_steps():
    env = VecPlatoonEnv(make_recipe(), n_envs=1)
    obs = env.reset([EpisodeSpec(constant_leader(), 0)])
    assert obs.available.all() and np.nanmax(obs.age_ms) == 0.0
    env = VecPlatoonEnv(_delay_recipe(150.0), n_envs=1)
    obs = env.reset([EpisodeSpec(constant_leader(), 0)])
    assert not obs.available[0, 0, 1]  # nothing has arrived yet
    for _ in range(3):
        res = env.step(np.zeros((1, 5)))
    obs = res.obs
    # a packet with 150 ms delay is usable ceil(1.5) = 2 steps after it was sent: age 200 ms
    assert obs.age_ms[0, 0, 1] == 200.0
    assert obs.held[0, 0, 1, 0] == env.position[0, 0] - 2 * 0.1 * 10.0


def test_logged_delay_is_the_age_the_decision_saw():
    env = VecPlatoonEnv(_delay_recipe(150.0), n_envs=1)
    obs = env.reset([EpisodeSpec(constant_leader(), 0)])
    for _ in range(4):
        res = env.step(np.zeros((1, 5)))
        np.testing.assert_array_equal(
            np.nan_to_num(res.arrays.delay_ms, nan=-1), np.nan_to_num(np.where(obs.available, obs.age_ms, np.nan), nan=-1)
        )
        obs = res.obs


def test_autoreset_starts_new_episodes_and_keeps_final_observation():
    r = make_recipe(leader={"window_steps": 20})
    env = VecPlatoonEnv(r, n_envs=2)
    specs = [EpisodeSpec(constant_leader(10.0), 0), EpisodeSpec(constant_leader(5.0), 0)]
    env.reset(specs)
    nxt = [EpisodeSpec(constant_leader(12.0), 0), EpisodeSpec(constant_leader(6.0), 0)]
    for _ in range(20):
        res = env.step(np.zeros((2, 5)), next_specs=nxt)
    assert res.truncated.all() and not res.terminated.any()
    assert res.arrays.episode.tolist() == [0, 0]
    assert env.episode.tolist() == [1, 1] and res.obs.step.tolist() == [0, 0]
    np.testing.assert_allclose(res.obs.speed_mps[:, 0], [12.0, 6.0])
    np.testing.assert_allclose(res.final_obs.speed_mps[:, 0], [10.0, 5.0])
    assert res.obs.available.all()  # the new episode's first broadcast arrived (ideal channel)


def test_a_blackout_window_an_autoreset_brings_darkens_that_episode_only():
    """Episodes without a window, then env 1 autoresets into one with steps [3, 6) dark: exactly those
    broadcasts lose every packet between vehicles (ideal channel otherwise), in env 1's second episode."""
    env = VecPlatoonEnv(make_recipe(leader={"window_steps": 10}), n_envs=2)
    plain = [EpisodeSpec(constant_leader(), 0), EpisodeSpec(constant_leader(), 0)]
    obs = env.reset(plain)
    nxt = [plain[0], EpisodeSpec(constant_leader(), 0, blackout_steps=(3, 6))]
    between = ~np.eye(env.N, dtype=bool)
    dark = set()
    for _ in range(30):  # three episodes of 10 steps
        res = env.step(np.zeros((2, 5)), next_specs=nxt)
        for e in range(2):  # res.arrays.dropped: the broadcast behind the observation `obs` decided on
            drops = res.arrays.dropped[e]
            assert not drops[~between].any()  # a vehicle always has its own state
            assert drops[between].all() or not drops[between].any()  # dark or ideal, nothing between
            if drops[between].all():
                dark.add((e, int(res.arrays.episode[e]), int(obs.step[e])))
        obs = res.obs
    assert dark == {(1, 1, 3), (1, 1, 4), (1, 1, 5), (1, 2, 3), (1, 2, 4), (1, 2, 5)}


def test_the_last_step_of_an_autoreset_episode_logs_that_episode_not_the_next_one():
    env = VecPlatoonEnv(make_recipe(leader={"window_steps": 20}, safety={"enabled": False}), n_envs=2)
    specs = [EpisodeSpec(constant_leader(10.0), 0), EpisodeSpec(constant_leader(5.0), 0)]
    env.reset(specs)
    for _ in range(20):
        res = env.step(np.full((2, 5), 0.5), next_specs=specs)
    assert res.truncated.all()
    final = res.final_obs  # the state the finished episode ended in
    np.testing.assert_array_equal(res.arrays.position_m, final.position_m)
    np.testing.assert_array_equal(res.arrays.speed_mps, final.speed_mps)
    np.testing.assert_array_equal(res.arrays.accel_mps2, final.accel_mps2)
    np.testing.assert_array_equal(res.arrays.command_mps2, final.last_command_mps2)
    assert np.all(res.arrays.command_mps2[:, 1:] == 0.5)
    assert not np.array_equal(res.obs.position_m, final.position_m)  # the next episode starts elsewhere


def test_collision_terminates_and_is_flagged():
    r = make_recipe(leader={"window_steps": 200}, safety={"enabled": False})  # the layer would prevent it
    env = VecPlatoonEnv(r, n_envs=1)
    env.reset([EpisodeSpec(constant_leader(10.0), 0)])
    u = np.zeros((1, 5))
    u[0, 4] = 3.0  # the last CAV accelerates into its predecessor
    for _ in range(200):
        res = env.step(u)
        if res.terminated.any():
            break
    assert res.terminated[0] and res.arrays.collided[0]
    assert res.arrays.gap_m[0, 5] <= 0


def _digest(recipe, seed):
    env = VecPlatoonEnv(recipe, n_envs=2, seed=seed)
    obs = env.reset([EpisodeSpec(NGSIM, 0), EpisodeSpec(NGSIM, 5)])
    ctl = make_controller(recipe)
    ctl.reset(2, env.N)
    h = hashlib.sha256()
    for _ in range(200):
        u, adj = ctl.act(obs)
        res = env.step(u, adj)
        for name in ("position_m", "speed_mps", "delay_ms", "dropped", "adjacency"):
            h.update(np.ascontiguousarray(getattr(res.arrays, name)).tobytes())
        obs = res.obs
    return h.hexdigest()


@pytest.mark.slow
def test_same_recipe_and_seed_give_identical_logged_data():
    r = make_recipe(algo={"name": "dwoc"}, channel={"model": "abstract"})
    assert _digest(r, 3) == _digest(r, 3)
    assert _digest(r, 3) != _digest(r, 4)
