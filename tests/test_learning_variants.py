"""dct's improvements over the paper's learner: reward knee, crash price and blame, smoothness, gate fixes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dct.agents import shaping
from dct.agents.learner import make_learner
from dct.agents.nets import MultiKeyGate, gate_entropy, gumbel_select
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.platoon.features import SPACING_SCALE_M
from tests.helpers import constant_leader, make_recipe

pytestmark = pytest.mark.usefixtures("one_torch_thread")


# --------------------------------------------------------------------------- reward compression
def test_knee_keeps_rewards_up_to_the_knee_and_is_smooth_beyond_it():
    r = torch.tensor([-0.5, -1.0, -2.0, -1e6])
    out = shaping.compress_knee(r, 1.0)
    assert torch.allclose(out[:2], r[:2])  # the paper's reward where driving is good (log1p gave -0.405)
    assert out[2] == pytest.approx(-(1.0 + math.log(2.0)))
    assert -16.0 < out[3] < -14.0
    eps = 1e-4  # C1 at the knee: both one-sided slopes are 1
    left = (shaping.compress_knee(torch.tensor(-1.0 + eps), 1.0) - shaping.compress_knee(torch.tensor(-1.0), 1.0)) / eps
    right = (shaping.compress_knee(torch.tensor(-1.0), 1.0) - shaping.compress_knee(torch.tensor(-1.0 - eps), 1.0)) / eps
    assert left == pytest.approx(1.0, abs=1e-3) and right == pytest.approx(1.0, abs=1e-3)
    assert shaping.compress_log1p(torch.tensor(-0.5), 1.0) == pytest.approx(-math.log(1.5))  # the old one, kept


def test_reward_floor_is_a_floor_of_a_platoon_that_stops_while_its_leader_races_away():
    recipe = make_recipe(leader={"window_steps": 150})
    env = VecPlatoonEnv(recipe, n_envs=1)
    env.reset([EpisodeSpec(constant_leader(recipe.platoon.speed_max_mps), 0)])
    worst = 0.0
    for _ in range(150):
        res = env.step(np.full((1, recipe.n_agents), recipe.platoon.accel_min_mps2))
        worst = min(worst, float(res.reward.min()))
    floor = shaping.reward_floor(recipe.platoon, recipe.reward, 150)
    assert floor < worst < 0.1 * floor  # a bound, and not a loose one


def test_a_crash_is_priced_below_any_continuation_unlike_the_old_pricing():
    recipe = make_recipe(leader={"window_steps": 600})
    tr = recipe.train
    floor = shaping.reward_floor(recipe.platoon, recipe.reward, 600)
    crash = shaping.crash_value(floor, tr.crash_reward, tr.reward_knee, tr.gamma)
    worst_continuation = float(shaping.compress_knee(torch.tensor(floor), tr.reward_knee)) / (1 - tr.gamma)
    assert crash < tr.gamma * worst_continuation  # the value of s' is at least the worst continuation
    diverged = float(shaping.compress_knee(torch.tensor(-1e6), tr.reward_knee)) / (1 - tr.gamma)
    assert crash < diverged
    # the paper variant's price (the numbers): cheaper than driving on diverged
    old = float(shaping.compress_log1p(torch.tensor(tr.crash_reward), tr.reward_knee)) / (1 - tr.gamma)
    assert old > float(shaping.compress_log1p(torch.tensor(-1e6), tr.reward_knee)) / (1 - tr.gamma)


def test_the_vehicles_in_a_collision_are_blamed_and_the_others_are_not():
    gaps = np.array([[np.nan, 5.0, 5.0, -0.2, 5.0],  # vehicle 3 ran into vehicle 2: agents 1 and 2
                     [np.nan, -0.1, 5.0, 5.0, 5.0],  # vehicle 1 ran into the leader: agent 0 only
                     [np.nan, 5.0, 5.0, 5.0, 5.0],  # a collision the gaps do not show: everyone
                     [np.nan, -1.0, 5.0, 5.0, 5.0]])  # no termination: nobody
    involved = shaping.involved_agents(gaps, np.array([True, True, True, False]))
    assert involved.tolist() == [[False, True, True, False], [True, False, False, False],
                                 [True, True, True, True], [False, False, False, False]]


def _learner(**train):
    recipe = make_recipe(algo={"name": "dct-marl", "hidden": 32}, train={"batch_size": 4, **train})
    return make_learner(recipe, 2)


def test_dct_shaping_charges_the_crash_to_the_involved_agents_and_lets_the_others_bootstrap():
    learner = _learner(shaping="dct")
    b = {"reward": torch.full((1, 5), -0.5), "done": torch.ones(1), "involved": torch.tensor([[0.0, 1, 1, 0, 0]])}
    r, boot = learner.reward(b), learner.bootstrap(b)
    assert torch.allclose(r[0, [0, 3, 4]], torch.tensor(-0.5))
    assert torch.allclose(r[0, [1, 2]], torch.tensor(-0.5 + learner.crash_value))
    assert boot.tolist() == [[1.0, 0.0, 0.0, 1.0, 1.0]]
    paper = _learner()
    assert paper.bootstrap(b).tolist() == [[0.0] * 5] and torch.all(paper.reward(b) < -100)


# --------------------------------------------------------------------------- smoothness
def test_smoothness_penalty_trains_the_policy_towards_equal_commands_in_consecutive_states():
    learner = _learner(smooth_weight=1.0)
    env = VecPlatoonEnv(learner.recipe, n_envs=2)
    obs = env.reset([EpisodeSpec(constant_leader(10.0), 0) for _ in range(2)])
    for k in range(12):
        u = np.full((2, 5), 2.0 if k % 2 else -2.0)  # a chattering history: consecutive states differ
        _, adj, extras = learner.act(obs, True)
        res = env.step(u, adj)
        learner.store(extras, u, res.reward, res.final_obs, res.terminated)
        obs = res.obs
    b = learner.sample(24)
    out = learner.policy(b, explore=True)

    def penalty():
        return float(learner.actor_penalty(b, out, None).detach())

    before = penalty()
    opt = torch.optim.Adam(learner.actor.parameters(), lr=1e-2)
    for _ in range(30):
        opt.zero_grad()
        learner.actor_penalty(b, out, None).backward()
        opt.step()
    assert before > 0 and penalty() < 0.2 * before
    assert float(_learner().actor_penalty(b, out, None)) == 0.0  # the paper's actor loss adds nothing


# --------------------------------------------------------------------------- gate
def test_a_silent_key_selects_nobody_even_when_candidates_are_available():
    logits = torch.full((3, 2, 4), -20.0)  # every candidate scored far below "nobody" (logit 0)
    mask = torch.ones(3, 4, dtype=torch.bool)
    assert gumbel_select(logits, mask, 1.0, explore=False, silence=True).sum() == 0
    assert torch.all(gumbel_select(logits, mask, 1.0, explore=False).sum(-1) == 1)  # the paper's gate must pick
    logits[..., 2] = 20.0
    picks = gumbel_select(logits, mask, 1.0, explore=False, silence=True)
    assert torch.all(picks[..., 2] == 1) and picks.sum() == 6


def test_gate_entropy_is_the_entropy_of_each_keys_choice():
    logits = torch.tensor([[[0.0, 0.0, 5.0]]])  # one key, three candidates, the third masked
    mask = torch.tensor([[True, True, False]])
    assert float(gate_entropy(logits, mask, silence=False)) == pytest.approx(math.log(2))
    assert float(gate_entropy(logits, mask, silence=True)) == pytest.approx(math.log(3))  # + nobody at logit 0


def test_w_v_bias_learns_only_when_a_key_can_choose_silence():
    torch.manual_seed(0)
    gate = MultiKeyGate(1, 3, 2, 8, keys=2)
    own, nbr, mask = torch.randn(1, 16, 3), torch.randn(1, 16, 4, 2), torch.ones(1, 16, 4, dtype=torch.bool)
    target = torch.tensor([1.0, 0.0, 0.0, 0.0])
    for silence, moves in ((False, False), (True, True)):
        gate.zero_grad()
        picks = gumbel_select(gate(own, nbr), mask, 1.0, explore=True, silence=silence)
        ((picks.max(dim=-2).values - target) ** 2).sum().backward()
        assert (gate.w_v.bias.grad.abs().max() > 1e-6) == moves


def test_gate_fixes_use_a_neutral_prior_for_the_leader_and_normalised_log_probs():
    recipe = make_recipe(algo={"name": "dct-marl", "hidden": 32, "gate_fixes": True}, train={"batch_size": 4})
    fixed, paper = make_learner(recipe, 2), _learner()
    env = VecPlatoonEnv(recipe, n_envs=2)
    obs = env.reset([EpisodeSpec(constant_leader(10.0), 0) for _ in range(2)])
    t = fixed._tensors(fixed.features(obs))
    bias, _ = fixed.gate_inputs(t["own"], t["nbr"], t["mask"])
    leader = (fixed.candidates == 0).expand_as(bias)
    assert torch.allclose(bias[leader], torch.tensor(math.log(0.5)))
    assert not torch.allclose(bias[~leader], torch.tensor(math.log(0.5)))
    assert fixed.log_prob_shift == pytest.approx(math.log(3.0)) and paper.log_prob_shift == 0.0
    assert fixed.policy(t, explore=True).gate_entropy is not None
    assert paper.policy(t, explore=True).gate_entropy is None


# --------------------------------------------------------------------------- learning-rate decay
def test_lr_scale_is_one_through_the_warm_up_then_linear_to_the_final_fraction():
    from dct.agents.schedule import lr_scale

    assert lr_scale(500, 1000, 11_000, None) == 1.0 == lr_scale(50_000, 1000, 11_000, None)
    assert lr_scale(500, 1000, 11_000, 0.1) == 1.0
    assert lr_scale(6000, 1000, 11_000, 0.1) == pytest.approx(0.55)
    assert lr_scale(11_000, 1000, 11_000, 0.1) == pytest.approx(0.1)
    assert lr_scale(20_000, 1000, 11_000, 0.1) == pytest.approx(0.1)  # a run resumed past its budget


@pytest.mark.parametrize("algo", ["dct-marl", "d3pg"])
def test_set_lr_scale_scales_the_recipe_rates_of_every_optimiser_and_survives_a_checkpoint(algo):
    recipe = make_recipe(algo={"name": algo}, train={"lr_actor": 1e-3, "lr_critic": 2e-3, "lr_prior": 4e-3})
    learner = make_learner(recipe, 1)
    learner.set_lr_scale(0.5)
    learner.set_lr_scale(0.5)  # relative to the recipe's rate, not compounding
    opts = learner._optimizers()
    assert {g["lr"] for o in opts.values() for g in o.param_groups} == (
        {5e-4, 1e-3, 2e-3} if algo == "dct-marl" else {5e-4, 1e-3}
    )
    fresh = make_learner(recipe, 1)
    fresh.load_state_dict(learner.state_dict())
    fresh.set_lr_scale(0.25)
    assert fresh._optimizers()["opt_critic"].param_groups[0]["lr"] == pytest.approx(5e-4)


# --------------------------------------------------------------------------- speed-relative inputs
@pytest.mark.parametrize("own_speed", [True, False])
def test_without_own_speed_a_platoon_in_equilibrium_looks_the_same_at_any_speed(own_speed):
    recipe = make_recipe(algo={"name": "dct-marl", "hidden": 32, "own_speed": own_speed},
                         platoon={"init_gap_noise_m": 0.0, "radar": True})
    learner = make_learner(recipe, 2)
    env = VecPlatoonEnv(recipe, n_envs=2)
    obs = env.reset([EpisodeSpec(constant_leader(5.0), 0), EpisodeSpec(constant_leader(28.0), 0)])
    f = learner.features(obs)
    assert learner.features.core_dim == 4 + own_speed  # accel, u_{t-1}, radar spacing and speed[, speed]
    same = np.allclose(f.own[0], f.own[1]) and np.allclose(f.nbr[0], f.nbr[1])
    assert same != own_speed  # the speed column is the only input that tells 5 from 28 m/s
    command, _ = learner.act(obs, explore=False)[:2]
    assert np.allclose(command[0], command[1]) != own_speed


def test_extrapolated_held_samples_remove_the_staleness_that_grows_with_speed():
    def nbr_at(speed_mps, extrapolate):
        recipe = make_recipe(
            algo={"name": "dct-marl", "hidden": 32, "own_speed": False, "extrapolate_held": extrapolate},
            platoon={"init_gap_noise_m": 0.0},
            channel={"model": "abstract", "abstract": {"delay": {"kind": "constant", "ms": 200}}},
        )
        learner = make_learner(recipe, 1)
        env = VecPlatoonEnv(recipe, n_envs=1)
        obs = env.reset([EpisodeSpec(constant_leader(speed_mps), 0)])
        for _ in range(5):  # cruising at the desired gaps: every true error is 0
            obs = env.step(np.zeros((1, recipe.n_agents))).obs
        f = learner.features(obs)
        assert f.mask.any()
        return f.nbr[0][f.mask[0]][:, 0] * SPACING_SCALE_M  # spacing error to each usable candidate, m

    slow, fast = nbr_at(5.0, False), nbr_at(28.0, False)
    assert np.abs(fast).max() > 4 * np.abs(slow).max() > 0.5  # a 200 ms old sample: about v * 0.2 s off
    assert np.allclose(nbr_at(5.0, True), 0.0, atol=1e-4) and np.allclose(nbr_at(28.0, True), 0.0, atol=1e-4)
