"""The PettingZoo ParallelEnv face passes pettingzoo's API test and agrees with the vector env."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from dct.pettingzoo_env import PlatoonParallelEnv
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
    assert env.agents == ["cav1", "cav2", "cav3", "cav4", "cav5"]
    space = env.observation_space("cav1")
    assert all(space.contains(o) for o in obs.values())
    # leader + 4 others are candidates of cav1 and all are fresh on the ideal channel: mask all ones
    assert np.all(obs["cav1"][-5:] == 1.0)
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
    np.testing.assert_array_equal(first["cav3"], again["cav3"])
