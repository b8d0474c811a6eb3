"""Classical controllers: tracking on an ideal channel, ZOH and ACC fallback under loss, DWOC weights."""

from dataclasses import replace

import numpy as np
import pytest

from dct.controllers.acc import acc_law
from dct.controllers.factory import make_controller
from dct.data.leaders import resolve_profile
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.methods import CLASSICAL_ALGOS
from dct.platoon.observe import P
from tests.helpers import constant_leader, make_recipe


def rollout(recipe, profile, steps=600):
    env = VecPlatoonEnv(recipe, n_envs=1)
    obs = env.reset([EpisodeSpec(profile, 0)])
    ctl = make_controller(recipe)
    ctl.reset(1, env.N)
    if getattr(ctl, "wants_preview", False):  # oracle-preview plans the episode from the leader's window
        ctl.preview(env.leader_speed, env.leader_accel, [(profile.name, 0)])
    out = []
    for _ in range(steps):
        u, adj = ctl.act(obs)
        res = env.step(u, adj)
        out.append((obs, u, adj, res))
        obs = res.obs
        if res.terminated.any():
            break
    return out


NGSIM = resolve_profile("i80_0400_veh2139", make_recipe().leader, 0.1)


@pytest.mark.slow
@pytest.mark.parametrize("algo", CLASSICAL_ALGOS)
def test_every_controller_follows_an_ngsim_leader_without_collision(algo):
    r = make_recipe(algo={"name": algo})
    trace = rollout(r, NGSIM)
    assert len(trace) == 600
    gaps = np.array([res.arrays.gap_m[0, 1:] for *_, res in trace])
    errs = np.array([res.arrays.spacing_error_m[0, 1:] for *_, res in trace])
    assert gaps.min() > 2.0
    assert np.sqrt(np.mean(errs**2)) < 1.5


def test_path_cacc_uses_leader_and_predecessor_and_falls_back_to_acc_under_total_loss():
    ideal = make_recipe(algo={"name": "path-cacc"})
    obs, u, adj, _ = rollout(ideal, NGSIM, steps=5)[-1]
    for r in range(1, 6):
        assert adj[0, 0, r] == 1 and adj[0, r - 1, r] == 1
    lossy = make_recipe(
        algo={"name": "path-cacc", "degraded": "acc"},
        channel={"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 1.0}}},
    )
    obs, u, adj, _ = rollout(lossy, NGSIM, steps=5)[-1]
    assert adj.sum() == 0
    np.testing.assert_allclose(u, acc_law(obs, lossy.algo.fallback, lossy.platoon))


def test_cacc_holds_the_last_sample_until_it_is_too_old():
    # one packet in 2 arrives: the held sample is at most 100 ms old, fresh enough -> no fallback
    r = make_recipe(algo={"name": "ploeg-cacc", "max_age_ms": 150.0},
                    channel={"model": "abstract",
                             "abstract": {"loss": {"kind": "gilbert-elliott", "p_good_to_bad": 1.0,
                                                   "p_bad_to_good": 1.0, "loss_good": 0.0, "loss_bad": 1.0},
                                          "delay": {"kind": "none"}}})
    trace = rollout(r, NGSIM, steps=40)
    used = np.array([adj[0, 0, 1] for _, _, adj, _ in trace])  # leader -> CAV1 is the predecessor link
    ages = np.array([obs.age_ms[0, 0, 1] for obs, *_ in trace])
    assert np.all(ages <= 100.0 + 1e-9)
    assert used.all()


def test_dwoc_weights_prefer_fresh_links():
    """CAV3 hears CAV2, CAV1 and the leader; the leader's sample is moved 5 m ahead. How far that moves CAV3's
    command is the leader's share of the weights: smaller when its link is stale (400 ms old, still usable)."""
    r = make_recipe(algo={"name": "dwoc", "predecessors": 3})
    obs = rollout(r, constant_leader(), steps=20)[-1][0]
    moved = obs.held.copy()
    moved[:, 0, 3, P] += 5.0

    def command(held, leader_age_ms):
        age = obs.age_ms.copy()
        age[:, 0, 3] = leader_age_ms
        ctl = make_controller(r)
        ctl.reset(1, obs.n_vehicles)
        u, adj = ctl.act(replace(obs, held=held, age_ms=age))
        assert adj[0, 0, 3] == adj[0, 1, 3] == adj[0, 2, 3] == 1
        return u[0, 2]

    shift_fresh = command(moved, 0.0) - command(obs.held, 0.0)
    shift_stale = command(moved, 400.0) - command(obs.held, 400.0)
    assert shift_fresh > 0 and shift_stale > 0  # a leader further ahead: CAV3 speeds up
    # weight ∝ hop_decay^2 exp(-age / age_scale) among three: 0.25 / 1.75 fresh, 0.034 / 1.534 stale
    assert shift_stale < 0.2 * shift_fresh
