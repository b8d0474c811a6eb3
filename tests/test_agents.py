"""DCT-MARL's parts: the gate, distance weights, causal labels, prior net, SAC on a toy task, checkpoints."""

from __future__ import annotations

import copy
import io

import numpy as np
import pytest
import torch

from dct.agents.dct_marl import DctMarl, balanced_bce, causal_kl, causal_labels, shaped_reward
from dct.agents.learner import make_learner
from dct.agents.nets import (
    Actor,
    AttentionCritic,
    PriorNet,
    adjacency_from_keys,
    distance_weights,
    gumbel_select,
)
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.methods import LEARNING_ALGOS, METHODS
from dct.platoon.features import FeatureBuilder, candidate_table
from tests.helpers import collect, constant_leader, make_recipe

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _recipe(**sections):
    sections.setdefault("algo", {"name": "dct-marl"})
    return make_recipe(**sections)


def _rollout(recipe, n_envs=2, steps=5, learner=None):
    env = VecPlatoonEnv(recipe, n_envs=n_envs)
    obs = env.reset([EpisodeSpec(constant_leader(10.0), 0) for _ in range(n_envs)])
    for _ in range(steps):
        u = np.zeros((n_envs, recipe.n_agents)) if learner is None else learner.act(obs, True)[0]
        obs = env.step(u).obs
    return env, obs


# --------------------------------------------------------------------------- gate
def test_gumbel_select_never_picks_a_masked_candidate_and_empty_rows_pick_nothing():
    gen = torch.Generator().manual_seed(0)
    logits = torch.randn(400, 3, 5, generator=gen) * 5
    mask = torch.rand(400, 5, generator=gen) < 0.4
    mask[:20] = False  # nothing available
    logits[:, :, 0] = 50.0  # the best-scored candidate is often masked: must still not be taken
    for explore in (True, False):
        keys = gumbel_select(logits, mask, tau=1.0, explore=explore, generator=gen)
        assert torch.all(keys[~mask.unsqueeze(1).expand_as(keys)] == 0)
        assert torch.all(keys[:20] == 0)
        per_key = keys.sum(-1)
        has = mask.any(-1)
        assert torch.allclose(per_key[has], torch.ones_like(per_key[has]))  # one-hot forward values
        assert set(keys.unique().tolist()) <= {0.0, 1.0}


def test_gate_selects_at_most_m_partners_and_only_available_ones():
    torch.manual_seed(0)
    keys = 2
    actor = Actor(own_dim=8, nbr_dim=6, hidden=32, groups=1, keys=keys, u_min=-3, u_max=3)
    own, nbr = torch.randn(64, 5, 8), torch.randn(64, 5, 5, 6)
    mask = torch.rand(64, 5, 5) < 0.6
    hop = torch.rand(5, 5) + 0.1
    out = actor(own, nbr, mask, hop, explore=True, generator=torch.Generator().manual_seed(1))
    count = out.selection.sum(-1)
    assert torch.all(count <= keys) and torch.all(count[mask.any(-1)] >= 1)
    assert torch.all(out.selection[~mask] == 0)
    assert torch.all((out.action >= -3) & (out.action <= 3))


def test_gradients_reach_the_gate_logits_through_the_straight_through_estimator():
    logits = torch.randn(8, 2, 5, requires_grad=True)
    mask = torch.ones(8, 5, dtype=torch.bool)
    mask[:, 4] = False
    values = torch.randn(8, 5)
    a = adjacency_from_keys(gumbel_select(logits, mask, 1.0, True, torch.Generator().manual_seed(0)))
    (a * values).sum().backward()
    assert logits.grad is not None and logits.grad[:, :, :4].abs().sum() > 0
    assert torch.all(logits.grad[:, :, 4] == 0)  # masked candidates get no gradient

    # end to end: the actor's action depends on the gate's weights only through the hard picks
    torch.manual_seed(0)
    actor = Actor(own_dim=8, nbr_dim=6, hidden=32, groups=1, keys=2, u_min=-3, u_max=3)
    out = actor(torch.randn(16, 5, 8), torch.randn(16, 5, 5, 6), torch.ones(16, 5, 5, dtype=torch.bool),
                torch.rand(5, 5) + 0.1, explore=True, generator=torch.Generator().manual_seed(2))
    out.action.sum().backward()
    assert actor.gate.w_v.weight.grad.abs().sum() > 0 and actor.gate.w_q.weight.grad.abs().sum() > 0


def test_distance_weights_follow_eq_26_over_the_selected_set():
    table = candidate_table(6, 5)
    fb = FeatureBuilder(make_recipe().platoon, 5, 500.0)
    hop_weight = torch.as_tensor(fb.hop_weight, dtype=torch.float32)
    sel = torch.zeros(1, 5, 5)
    sel[0, 2, [0, 1, 3]] = 1.0  # agent 2 = vehicle 3 listens to vehicles 0, 1 and 4
    omega = distance_weights(sel, hop_weight)
    assert torch.allclose(omega.sum(-1)[0, 2], torch.tensor(1.0))
    i = 3
    chosen = table[2, [0, 1, 3]]
    expected = 2.0 ** -np.abs(chosen - i) / np.sum(2.0 ** -np.abs(chosen - i))
    np.testing.assert_allclose(omega[0, 2, [0, 1, 3]].numpy(), expected, rtol=1e-6)
    assert torch.all(omega[0, 2, [2, 4]] == 0)
    assert torch.all(omega[0, 0] == 0)  # nothing selected: no weight anywhere


# --------------------------------------------------------------------------- causal labels and prior
def test_causal_kl_is_large_when_u_j_shifts_the_best_u_i_and_zero_when_q_ignores_it():
    grid = torch.linspace(-3, 3, 11)
    u_j = torch.linspace(-2.5, 2.5, 8)
    coupled = -((grid[None, :] - u_j[:, None]) ** 2) * 4.0  # (S, G): best u_i = u_j
    ignores = -((grid[None, :] - 1.0) ** 2).expand(8, 11) * 4.0
    assert causal_kl(coupled, temperature=1.0) > 1.0
    assert causal_kl(ignores, temperature=1.0).abs() < 1e-6
    # batched: the same through leading dims
    q = torch.stack([coupled, ignores])
    kl = causal_kl(q, 1.0)
    assert kl[0] > 1.0 and kl[1].abs() < 1e-6


def test_causal_labels_mark_the_pairs_above_the_percentile():
    kl = torch.arange(10.0).reshape(2, 5)
    valid = torch.ones(2, 5, dtype=torch.bool)
    valid[1, 4] = False
    labels = causal_labels(kl, valid, 60.0)
    # valid KLs 0..8: the 60th percentile is 4.8, so 5, 6, 7, 8 are labelled
    assert labels.sum() == 4 and labels[1, :4].all() and not labels[1, 4] and not labels[0].any()


@pytest.mark.slow
def test_pairwise_critic_sweep_matches_the_full_critic():
    torch.manual_seed(0)
    critic = AttentionCritic(obs_dim=7, hidden=32, action_scale=3.0)
    obs, base = torch.randn(3, 4, 7), torch.rand(3, 4) * 6 - 3
    samples, grid = torch.rand(2, 3, 4) * 6 - 3, torch.linspace(-3, 3, 5)
    q = critic.pairwise(obs, base, samples, grid)  # (S, B, A_i, A_j, G)
    i, j, s, g = 1, 3, 1, 4
    u_others = base.clone()
    u_others[:, j] = samples[s, :, j]
    u_self = base.clone()
    u_self[:, i] = grid[g]
    full = critic(obs, u_self, u_others)[0, :, i]
    torch.testing.assert_close(q[s, :, i, j, g], full, rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_prior_net_learns_a_separable_toy_labelling():
    torch.manual_seed(0)
    net = PriorNet(own_dim=4, nbr_dim=6, hidden=32)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    own, nbr = torch.randn(256, 3, 4), torch.randn(256, 3, 5, 6)
    labels = (nbr[..., 0] + 0.5 * own[..., None, 1] > 0.8)  # unbalanced (~25 % positive), separable
    valid = torch.ones_like(labels)
    for _ in range(300):
        loss = balanced_bce(net(own, nbr), labels, valid)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        pred = net(own, nbr) > 0
    assert (pred == labels).float().mean() > 0.95
    assert (pred & labels).sum() / labels.sum() > 0.9  # the minority class is learnt too


def test_shaped_reward_keeps_small_rewards_compresses_large_ones_and_makes_crashing_costly():
    r = torch.tensor([[-0.01, -1e6]])
    out = shaped_reward(r, torch.tensor([0.0]), 1.0, -1e4, 0.99)
    assert abs(out[0, 0] + 0.01) < 1e-4  # the paper's reward where driving is good
    assert -20.0 < out[0, 1] < -10.0  # a diverged platoon still has a slope, but a bounded one
    crash = shaped_reward(r, torch.tensor([1.0]), 1.0, -1e4, 0.99)
    assert torch.all(crash - out < -500.0)  # a collision is worse than many steps of large errors


@pytest.mark.slow
def test_prior_step_trains_on_causal_labels():
    recipe = _recipe(train={"batch_size": 16}, algo={"name": "dct-marl", "hidden": 32, "prior_every_updates": 1})
    learner = DctMarl(recipe, 2)
    collect(learner, *_rollout(recipe), 10)
    b = learner.sample(16)
    labels, valid = learner.causal_targets(b)
    leader_slot = torch.as_tensor(learner.features.candidates == 0)
    assert not valid[:, leader_slot].any() and not labels[:, leader_slot].any()  # the leader has no action
    share = labels[valid].float().mean()
    assert 0.3 < share < 0.5  # about 1 - δ of the follower pairs
    stats = learner.update()
    assert {"critic", "actor", "alpha", "prior", "prior_accuracy", "grad_critic", "grad_actor"} <= set(stats)


# --------------------------------------------------------------------------- the learner on the env
@pytest.mark.slow  # seconds: kept out of the fast subset
def test_act_returns_commands_in_bounds_and_an_adjacency_of_available_partners():
    recipe = _recipe(channel={"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 0.5},
                                                                "delay": {"kind": "uniform", "low_ms": 10, "high_ms": 300}}})
    learner = make_learner(recipe, 3)
    env, obs = _rollout(recipe, n_envs=3, steps=8)
    for _ in range(10):
        u, adj, extras = learner.act(obs, explore=True)
        assert u.shape == (3, 5) and np.all(np.abs(u) <= 3.0)
        assert adj.shape == (3, 6, 6) and adj.dtype == np.int8
        assert np.all(adj <= obs.available)  # never listens to a lost or too-old sample
        assert np.all(adj.sum(axis=1)[:, 1:] <= recipe.algo.keys) and np.all(adj[:, :, 0] == 0)
        obs = env.step(u, adj).obs


def _toy_recipe():
    # one follower behind a constant-speed leader, starting off its desired gap: learn to close it
    return _recipe(
        seed=3,
        platoon={"n_vehicles": 2, "init_gap_noise_m": 4.0, "radar": True},
        leader={"window_steps": 60},
        algo={"name": "dct-marl", "hidden": 64, "max_neighbours": 1, "keys": 1},
        train={"batch_size": 64, "lr_actor": 1e-3, "lr_critic": 1e-3, "gamma": 0.95, "polyak": 0.02},
    )


def _toy_return(learner, recipe, episodes=8):
    env = VecPlatoonEnv(recipe, n_envs=episodes, seed=99)
    obs = env.reset([EpisodeSpec(constant_leader(8.0), 0) for _ in range(episodes)])
    total, alive = np.zeros(episodes), np.ones(episodes, dtype=bool)
    for _ in range(recipe.leader.window_steps):
        u, adj, _ = learner.act(obs, explore=False)
        res = env.step(u, adj)
        total += np.where(alive, res.reward[:, 0], 0.0)
        alive &= ~(res.terminated | res.truncated)
        obs = res.obs
    return total.mean()


@pytest.mark.slow
def test_sac_improves_the_return_of_a_one_vehicle_toy_task():
    torch.manual_seed(0)
    recipe = _toy_recipe()
    n_envs = 8
    learner = make_learner(recipe, n_envs)
    before = _toy_return(learner, recipe)
    env = VecPlatoonEnv(recipe, n_envs=n_envs)
    spec = [EpisodeSpec(constant_leader(8.0), 0)] * n_envs
    obs = env.reset(spec)
    for step in range(600):  # 4,800 env steps
        u, adj, extras = learner.random_act(obs) if step < 30 else learner.act(obs, explore=True)
        res = env.step(u, adj, next_specs=spec)
        learner.store(extras, u, res.reward, res.final_obs, res.terminated)
        obs = res.obs
        if step >= 30:
            learner.update()
    after = _toy_return(learner, recipe)
    assert after > 0.3 * before  # rewards are negative: the cost falls by more than two thirds


# --------------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize(
    ("name", "share_actor"),
    [("dct-marl", True), *(pytest.param(m, True, marks=pytest.mark.slow) for m in LEARNING_ALGOS if m != "dct-marl"),
     pytest.param("dct-marl", False, marks=pytest.mark.slow)],
)
def test_checkpoint_round_trip_through_bytes_gives_identical_actions_and_updates(name, share_actor):
    algo = {"name": name, "hidden": 32, "share_actor": share_actor}
    if METHODS[name].uses_prior:
        algo["prior_every_updates"] = 1
    recipe = _recipe(train={"batch_size": 8}, algo=algo)
    a = make_learner(recipe, 2)
    env, obs = _rollout(recipe)
    obs, _ = collect(a, env, obs, 10)
    for _ in range(3):
        a.update()
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    sd = torch.load(io.BytesIO(buf.getvalue()), weights_only=True)
    b = make_learner(recipe.model_copy(update={"seed": 7}), 2)
    b.load_state_dict(sd)
    # the transitions are not part of a checkpoint: give b a copy of a's (its sampling RNG comes from sd)
    b.buffer = copy.deepcopy(a.buffer)
    b.buffer.rng.bit_generator.state = sd["buffer_rng"]
    for explore in (False, True):
        ua, adj_a, _ = a.act(obs, explore)
        ub, adj_b, _ = b.act(obs, explore)
        np.testing.assert_array_equal(ua, ub)
        np.testing.assert_array_equal(adj_a, adj_b)
    assert b.updates == a.updates == 3
    # the next update continues identically: same batch, same optimiser moments, same α
    assert a.update() == b.update()
    for (name_a, pa), (_, pb) in zip(a.actor.named_parameters(), b.actor.named_parameters(), strict=True):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0, msg=name_a)
    assert ("log_alpha" in sd) == (not METHODS[name].deterministic)


def test_loading_a_checkpoint_of_another_method_is_refused():
    from dct.core.errors import CheckpointError

    sd = make_learner(_recipe(algo={"name": "dec-marl", "hidden": 32}), 1).state_dict()
    with pytest.raises(CheckpointError):
        make_learner(_recipe(algo={"name": "dct-marl", "hidden": 32}), 1).load_state_dict(sd)


def test_a_checkpoint_that_does_not_fit_the_networks_is_one_line_naming_run_and_file():
    from types import SimpleNamespace

    from dct.core.errors import CheckpointError
    from dct.record.checkpoint import restore_learner

    run = SimpleNamespace(id="20260101-000000-t-s0-abcdef", dir=None)
    small = make_learner(_recipe(algo={"name": "dct-marl", "hidden": 16}), 1).state_dict()
    wide = make_learner(_recipe(algo={"name": "dct-marl", "hidden": 32}), 1)
    keyless = {k: v for k, v in wide.state_dict().items() if k != "updates"}
    for sd, reason in ((small, "size mismatch"), (keyless, "updates")):
        with pytest.raises(CheckpointError) as info:
            restore_learner(wide, {"learner": sd}, run, 300)
        message = str(info.value)
        assert message.startswith(f"run {run.id}: checkpoint-300.pt does not fit this recipe's networks (")
        assert reason in message and "\n" not in message


def test_same_recipe_and_seed_give_identical_actions_and_updates():
    recipe = _recipe(train={"batch_size": 8}, algo={"name": "dct-marl", "hidden": 32, "prior_every_updates": 2})
    runs = []
    for _ in range(2):
        learner = make_learner(recipe, 2)
        _, trace = collect(learner, *_rollout(recipe), 8)
        trace.append([sorted(learner.update().items()) for _ in range(3)])
        runs.append(trace)
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(np.asarray(a, dtype=object), np.asarray(b, dtype=object))
