"""The optimised DCT-MARL update computes the losses and gradients of the readable reference (reference_update.py)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from dct.agents.learner import make_learner
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from tests import reference_update
from tests.helpers import collect, constant_leader, make_recipe

pytestmark = pytest.mark.usefixtures("one_torch_thread")
RTOL = 1e-5


def _twins(algo: dict, batch: int = 64):
    """Two learners in the same state with the same transitions in their buffers."""
    recipe = make_recipe(algo=algo, train={"batch_size": batch}, platoon={"radar": True})
    a = make_learner(recipe, 4)
    env = VecPlatoonEnv(recipe, n_envs=4)
    obs = env.reset([EpisodeSpec(constant_leader(10.0 + e), 0) for e in range(4)])
    collect(a, env, obs, 2 * batch // 4)
    b = make_learner(recipe, 4)
    b.load_state_dict(copy.deepcopy(a.state_dict()))
    b.buffer = copy.deepcopy(a.buffer)
    return a, b


def _close(x: float, y: float) -> bool:
    return (np.isnan(x) and np.isnan(y)) or abs(x - y) <= RTOL * max(abs(x), abs(y), 1e-3)


@pytest.mark.parametrize("hidden", [32, 128])
def test_optimised_update_matches_the_reference_losses_gradients_and_parameters(hidden):
    fast, ref = _twins({"name": "dct-marl", "hidden": hidden, "prior_every_updates": 2})
    for k in range(5):  # updates 0, 2, 4 run the prior net's step (causal labels, pairwise sweep)
        got, want = fast.update(), reference_update.update(ref)
        assert got.keys() == want.keys(), k
        bad = {n: (got[n], want[n]) for n in got if not _close(got[n], want[n])}
        assert not bad, f"update {k}: {bad}"
        assert ("prior" in got) == (k % 2 == 0)
    nets = ("actor", "critic", "critic_target", "prior")
    for name in nets:
        for (pname, p), q in zip(getattr(fast, name).named_parameters(), getattr(ref, name).parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=RTOL, atol=1e-7, msg=f"{name}.{pname}")
    torch.testing.assert_close(fast.log_alpha, ref.log_alpha, rtol=RTOL, atol=1e-7)


def test_pairwise_sweep_matches_the_reference_bit_for_bit():
    fast, _ = _twins({"name": "dct-marl", "hidden": 64})
    b = fast.sample(16)
    g = torch.Generator().manual_seed(0)
    base = torch.rand(b["action"].shape, generator=g) * 6 - 3
    samples = torch.rand((8, *b["action"].shape), generator=g) * 6 - 3
    grid = torch.linspace(-3.0, 3.0, 11)
    got = fast.critic.pairwise(b["critic"], base, samples, grid)
    want = reference_update.pairwise(fast.critic, b["critic"], base, samples, grid)
    assert got.shape == want.shape == (8, 16, fast.n_agents, fast.n_agents, 11)
    torch.testing.assert_close(got, want, rtol=0, atol=0)


def test_the_gate_bias_is_the_prior_nets_log_score_with_and_without_autograd():
    fast, _ = _twins({"name": "dct-marl", "hidden": 32})
    b = fast.sample(16)
    want = torch.nn.functional.logsigmoid(reference_update.prior_logits(fast.prior, b["own"], b["nbr"]))
    fast.with_gate_inputs(b)
    torch.testing.assert_close(b["gate_bias"], want.detach(), rtol=0, atol=0)
    torch.testing.assert_close(fast.prior(b["own"], b["nbr"]), reference_update.prior_logits(fast.prior, b["own"], b["nbr"]))


def _separate_passes(learner) -> None:
    """The update with every actor pass encoding its observations afresh (no shared Actor.encode)."""
    learner.with_actor_code = lambda obs, prefix="": None


def test_shared_actor_encodings_compute_the_separate_passes_update():
    """dct's recipe (gate_fixes, CAPS smoothness, shaping dct, residual): the sampled and deterministic actor
    passes over s and s' share one encoding each. The forward values are the separate passes' bit for bit
    (update 0's losses precede any actor step); the gradients sum in another order, so later updates agree
    to float rounding."""
    algo = {"name": "dct-marl", "hidden": 32, "prior_every_updates": 2, "gate_fixes": True,
            "residual": {"base": {"name": "path-cacc", "c1": 0.0}, "range_mps2": 0.3}}
    recipe = make_recipe(algo=algo, train={"batch_size": 64, "smooth_weight": 0.05, "shaping": "dct"},
                         platoon={"radar": True})
    fast = make_learner(recipe, 4)
    env = VecPlatoonEnv(recipe, n_envs=4)
    obs = env.reset([EpisodeSpec(constant_leader(10.0 + e), 0) for e in range(4)])
    collect(fast, env, obs, 32)
    plain = make_learner(recipe, 4)
    plain.load_state_dict(copy.deepcopy(fast.state_dict()))
    plain.buffer = copy.deepcopy(fast.buffer)
    _separate_passes(plain)
    for k in range(8):  # updates 0, 2, 4, 6 run the prior net's step on the freshly stepped actor
        got, want = fast.update(), plain.update()
        assert got.keys() == want.keys(), k
        if k == 0:
            assert got["critic"] == want["critic"] and got["actor"] == want["actor"]
        bad = {n: (got[n], want[n]) for n in got if not _close(got[n], want[n])}
        assert not bad, f"update {k}: {bad}"
    assert "actor_code" not in fast.sample(4)
    for name in ("actor", "critic", "critic_target", "prior"):
        for (pname, p), q in zip(getattr(fast, name).named_parameters(), getattr(plain, name).parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=RTOL, atol=1e-7, msg=f"{name}.{pname}")
    torch.testing.assert_close(fast.log_alpha, plain.log_alpha, rtol=RTOL, atol=1e-7)


@pytest.mark.parametrize("groups", [1, 3])
def test_a_layer_split_by_input_features_is_the_layer_on_their_concatenation(groups):
    from dct.agents.nets import GroupLinear

    torch.manual_seed(0)
    layer = GroupLinear(groups, 12, 7)
    x1, x2 = torch.randn(groups, 5, 4, 8), torch.randn(groups, 5, 4, 4)
    got = layer.split_in(x2, 8, 12, layer.split_in(x1, 0, 8))
    torch.testing.assert_close(got, layer(torch.cat([x1, x2], dim=-1)), rtol=1e-6, atol=1e-6)


def test_polyak_moves_every_target_parameter_as_the_per_tensor_lerp():
    from dct.agents.nets import AttentionCritic, polyak

    online, target = AttentionCritic(20, 32, 1.0), AttentionCritic(20, 32, 1.0)
    pairs = zip(target.parameters(), online.parameters(), strict=True)
    want = [t.detach().clone().lerp_(o.detach(), 0.005) for t, o in pairs]
    polyak(target, online, 0.005)
    for got, w in zip(target.parameters(), want, strict=True):
        torch.testing.assert_close(got, w, rtol=0, atol=0)
