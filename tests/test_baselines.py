"""The MARL baselines as variants of the backbone: LEB-MARL's delay-blind state, DEC-MARL's fixed topology, D3PG."""

from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import pytest
import torch

from dct.agents.d3pg import D3pg
from dct.agents.dct_marl import DctMarl
from dct.agents.dec_marl import DecMarl
from dct.agents.learner import make_learner
from dct.agents.leb_marl import LebMarl
from dct.agents.nets import AttentionCritic
from dct.core.errors import RecipeError
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.methods import LEARNING_ALGOS
from dct.methods import METHODS as REGISTRY
from tests.helpers import collect, constant_leader, make_recipe

LOSSY = {"model": "abstract", "max_age_ms": 300,
         "abstract": {"loss": {"kind": "bernoulli", "p": 0.4}, "delay": {"kind": "uniform", "low_ms": 10, "high_ms": 250}}}
METHODS = list(LEARNING_ALGOS)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _recipe(algo: str, **algo_fields):
    return make_recipe(algo={"name": algo, "hidden": 32, **algo_fields}, channel=LOSSY, train={"batch_size": 16})


def _lossy_obs(recipe, n_envs=4, steps=12):
    env = VecPlatoonEnv(recipe, n_envs=n_envs)
    obs = env.reset([EpisodeSpec(constant_leader(10.0), 0) for _ in range(n_envs)])
    for _ in range(steps):
        obs = env.step(np.zeros((n_envs, recipe.n_agents))).obs
    return env, obs


def _older(obs, extra_ms):
    """The same held samples, each `extra_ms` older (and unavailable where that passes max_age)."""
    off = ~np.eye(obs.n_vehicles, dtype=bool)
    age = np.where(off & ~np.isnan(obs.age_ms), obs.age_ms + extra_ms, obs.age_ms)
    available = np.where(off, ~np.isnan(age) & (np.nan_to_num(age, nan=np.inf) <= LOSSY["max_age_ms"]), True)
    return replace(obs, age_ms=age, available=available)


def test_factory_dispatches_on_the_algo_name():
    kinds = {"dct-marl": DctMarl, "dec-marl": DecMarl, "leb-marl": LebMarl, "d3pg": D3pg}
    assert set(kinds) == set(LEARNING_ALGOS)  # a new learning method needs its line here
    for name, cls in kinds.items():
        learner = make_learner(_recipe(name), 1)
        assert type(learner) is cls
        # the registry's flags are what the learner is built with
        m = REGISTRY[name]
        assert learner.features.with_delay == m.with_delay
        assert (learner.actor.gate is not None) == (m.gate == "keys")
        assert (learner.prior is not None) == m.uses_prior
        assert hasattr(learner, "log_alpha") == (not m.deterministic) == learner.actor.stochastic
    with pytest.raises(RecipeError):
        make_learner(make_recipe(algo={"name": "dwoc"}), 1)


def test_leb_marl_features_ignore_delays_while_dct_marl_features_see_them():
    _, obs = _lossy_obs(_recipe("dct-marl"))
    older = _older(obs, 120.0)
    assert (older.available != obs.available).any()  # some samples turned stale
    leb = LebMarl(_recipe("leb-marl"), 4).features
    a, b = leb(obs), leb(older)
    for name in ("own", "nbr", "mask", "true"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    dct = DctMarl(_recipe("dct-marl"), 4).features
    a, b = dct(obs), dct(older)
    assert not np.array_equal(a.nbr, b.nbr) and not np.array_equal(a.mask, b.mask)
    # ages alone (no sample crossing max_age) still change DCT-MARL's state
    small = _older(obs, 1.0)
    assert not np.array_equal(dct(obs).nbr, dct(small).nbr)
    assert np.array_equal(leb(obs).nbr, leb(small).nbr)


def test_leb_marl_state_has_no_last_command():
    _, obs = _lossy_obs(_recipe("dct-marl"))
    moved = replace(obs, last_command_mps2=obs.last_command_mps2 + 1.0)
    leb = LebMarl(_recipe("leb-marl"), 4).features
    np.testing.assert_array_equal(leb(obs).own, leb(moved).own)
    dct = DctMarl(_recipe("dct-marl"), 4).features
    assert not np.array_equal(dct(obs).own, dct(moved).own)


def test_dec_marl_listens_to_leader_and_predecessor_wherever_available():
    recipe = _recipe("dec-marl")
    learner = make_learner(recipe, 4)
    env, obs = _lossy_obs(recipe)
    n = recipe.platoon.n_vehicles
    for _ in range(10):
        u, adj, _ = learner.act(obs, explore=True)
        expected = np.zeros_like(adj)
        for r in range(1, n):
            for s in {0, r - 1}:
                expected[:, s, r] = obs.available[:, s, r]
        np.testing.assert_array_equal(adj, expected)
        obs = env.step(u, adj).obs
    assert learner.prior is None and learner.actor.gate is None


def test_d3pg_critic_sees_no_other_agents_actions_and_has_no_attention():
    learner = make_learner(_recipe("d3pg"), 2)
    assert not any(isinstance(m, AttentionCritic) for m in learner.critic.modules())
    torch.manual_seed(0)
    obs = torch.randn(8, 5, learner.features.critic_dim)
    u = torch.rand(8, 5) * 6 - 3
    q = learner.critic(obs, u)
    others = u.clone()
    others[:, 1:] = -others[:, 1:]
    q2 = learner.critic(obs, torch.cat([u[:, :1], others[:, 1:]], dim=1))
    torch.testing.assert_close(q[:, :, 0], q2[:, :, 0])  # agent 0's Q ignores the others' actions
    # and its input is the agent's own observation only: the true state columns do not enter
    cut = obs.clone()
    cut[..., -4:] = 0.0
    torch.testing.assert_close(learner.critic(cut, u), q)
    # the first layer's width is own observation + own action: nothing else fits in
    assert learner.critic.fc1.weight.shape[1] == learner.features.critic_dim - 4 + 1


def test_d3pg_topology_head_never_picks_an_unavailable_neighbour():
    recipe = _recipe("d3pg")
    learner = make_learner(recipe, 4)
    env, obs = _lossy_obs(recipe)
    picked = 0
    for _ in range(20):
        u, adj, _ = learner.act(obs, explore=True)
        assert np.all(adj <= obs.available)
        assert np.all(np.abs(u) <= 3.0)
        picked += adj.sum()
        obs = env.step(u, adj).obs
    assert picked > 0


def test_leb_marl_gate_uses_the_prior_threshold_among_held_samples():
    recipe = _recipe("leb-marl", prior_threshold=0.0)  # every held candidate passes: top-m by score
    learner = make_learner(recipe, 4)
    env, obs = _lossy_obs(recipe)
    _, adj, extras = learner.act(obs, explore=False)
    np.testing.assert_array_equal(extras["selection"].sum(-1), np.minimum(extras["mask"].sum(-1), 2))
    never = make_learner(_recipe("leb-marl", prior_threshold=1.0), 4)
    assert never.act(obs, explore=False)[1].sum() == 0


@pytest.mark.parametrize("algo", METHODS)
def test_every_method_trains_a_few_steps_and_round_trips_its_checkpoint(algo):
    recipe = _recipe(algo, prior_every_updates=1) if algo in ("dct-marl", "leb-marl") else _recipe(algo)
    learner = make_learner(recipe, 4)
    env, obs = _lossy_obs(recipe, steps=2)
    obs, _ = collect(learner, env, obs, 6, warmup=True)
    assert learner.ready()
    for _ in range(3):
        stats = learner.update()
    assert all(np.isfinite(v) for v in stats.values())
    assert ("prior" in stats) == (algo in ("dct-marl", "leb-marl"))
    assert ("alpha" in stats) == (algo != "d3pg")
    buf = io.BytesIO()
    torch.save(learner.state_dict(), buf)
    other = make_learner(recipe, 4)
    other.load_state_dict(torch.load(io.BytesIO(buf.getvalue()), weights_only=True))
    np.testing.assert_array_equal(learner.act(obs, False)[0], other.act(obs, False)[0])
