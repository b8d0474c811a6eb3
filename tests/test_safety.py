"""The safety layer: its stopping guarantee on the discrete CAV model, its call site, logs, metrics, stress suite."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from dct.analysis.metrics import safety_intervention_rate
from dct.controllers.factory import make_controller
from dct.core.recipe import PlatoonConfig, SafetyConfig
from dct.loops.stress import stress_rows
from dct.platoon.dynamics import step_vehicles
from dct.platoon.safety import command_bound_mps2, filter_command
from tests.helpers import make_recipe

SAFETY = SafetyConfig()
HORIZON_STEPS = 300  # 30 s: every case of the grid has come to rest


def worst_case_min_gaps(cases: list[tuple], shielded: bool) -> np.ndarray:
    """For each case (v0, gap0, tau_s, a0, brake_at_step): the follower commands +3 m/s^2 throughout
    (through the filter if shielded); the predecessor cruises at v0, then from brake_at_step brakes at the
    physical limit to standstill. Returns the smallest gap each case sees. The cases of one tau_s run side
    by side as arrays: elementwise, so each case's numbers are those of running it alone."""
    smallest = np.empty(len(cases))
    for tau_s in sorted({case[2] for case in cases}):
        index = [i for i, case in enumerate(cases) if case[2] == tau_s]
        v0, gap0, _, a0, brake_at_step = (np.array([cases[i][j] for i in index], dtype=float) for j in range(5))
        cfg = PlatoonConfig(tau_s=tau_s)
        brake = -cfg.accel_min_mps2
        xp, vp = gap0 + cfg.length_m, v0.copy()
        xf, vf, af = np.zeros_like(v0), v0.copy(), a0
        seen = gap0.copy()
        for k in range(HORIZON_STEPS):
            u = np.full_like(v0, cfg.accel_max_mps2)
            if shielded:
                u, _ = filter_command(u, xp - xf - cfg.length_m, vp - vf, vf, af, cfg, SAFETY)
            vp = np.where(k >= brake_at_step, np.maximum(vp - brake * cfg.dt_s, 0.0), vp)
            xp = xp + cfg.dt_s * vp
            xf, vf, af = step_vehicles(xf, vf, af, u, cfg)
            seen = np.minimum(seen, xp - xf - cfg.length_m)
        smallest[index] = seen
    return smallest


GRID = list(itertools.product([0.0, 5.0, 12.0, 20.0, 30.0], [2.0, 6.0, 15.0, 35.0, 60.0], [0.1, 0.5, 1.0],
                              [-3.0, 0.0, 3.0], [0, 25, 80]))


def _starts_safe(v0: float, gap0: float, tau_s: float, a0: float) -> bool:
    cfg = PlatoonConfig(tau_s=tau_s)
    return bool(command_bound_mps2(np.array(gap0), np.array(0.0), np.array(v0), np.array(a0), cfg, SAFETY)
                >= cfg.accel_min_mps2)


@pytest.mark.slow  # seconds: kept out of the fast subset
def test_filter_keeps_min_gap_behind_a_predecessor_braking_at_the_limit_for_a_grid_of_states() -> None:
    safe_starts = [case for case in GRID if _starts_safe(*case[:4])]
    assert len(safe_starts) > len(GRID) / 2  # the guarantee is checked on most of the grid, not a corner of it
    worst = worst_case_min_gaps(safe_starts, shielded=True).min()
    assert worst >= SAFETY.min_gap_m - 1e-9
    # the same full-throttle follower without the filter runs into the predecessor in most of these cases
    unshielded = worst_case_min_gaps(safe_starts, shielded=False)
    assert sum(unshielded <= 0) > len(safe_starts) / 2


@pytest.mark.parametrize("tau_s", [0.1, 0.3, 0.5])
def test_states_at_the_cthp_gap_start_inside_the_safe_set(tau_s: float) -> None:
    # h = 1 s covers the lag up to the recipes' 0.5 s (a 1 s lag would need a longer headway)
    cfg = PlatoonConfig(tau_s=tau_s)
    for v in (0.0, 10.0, 20.0, 30.0):
        assert _starts_safe(v, cfg.standstill_m + cfg.headway_s * v, tau_s, 0.0), v


def test_filter_is_inactive_far_away_and_never_raises_a_command() -> None:
    cfg = PlatoonConfig()
    rng = np.random.default_rng(0)
    shape = (16, 5)
    speed = rng.uniform(0, 30, shape)
    accel = rng.uniform(-3, 3, shape)
    command = rng.uniform(-3, 3, shape)
    safe, delta = filter_command(command, np.full(shape, 250.0), rng.uniform(-5, 5, shape), speed, accel, cfg,
                                 SAFETY)
    assert np.array_equal(safe, command) and np.all(delta == 0.0)
    close, delta = filter_command(command, rng.uniform(1, 10, shape), rng.uniform(-5, 0, shape), speed, accel, cfg,
                                  SAFETY)
    assert np.all(close <= command) and np.all(delta <= 0) and (delta < 0).any()
    assert np.all(close >= cfg.accel_min_mps2)


def test_intervention_rate_counts_the_steps_the_command_was_cut() -> None:
    delta = np.array([[np.nan, 0.0, -1.0], [np.nan, -0.2, 0.0], [np.nan, 0.0, 0.0], [np.nan, -1e-9, 0.0]])
    assert np.allclose(safety_intervention_rate(delta), [0.25, 0.25])


def _blackout_brake(**sections):
    return make_recipe(
        algo={"name": "path-cacc", "degraded": "acc"},  # the ACC fallback (the kalman mode holds this brake)
        platoon={"n_vehicles": 6},
        leader={"source": "synthetic", "window_steps": 600},
        channel={"model": "ideal"},
        eval={"profiles": ["stress-brake-30-0"], "seeds": [0]},
        **sections,
    )


@pytest.mark.parametrize("backend", ["numpy", "sumo"])
def test_blackout_emergency_brake_collides_without_the_layer_and_not_with_it(backend: str) -> None:
    # PATH CACC under a blackout falls back to ACC, which cannot hold a 30 -> 0 brake at -3 m/s^2
    rows = stress_rows(_blackout_brake(), make_controller, conditions=("blackout",), safety=(False, True),
                       leaders=["stress-brake-30-0"], backend=backend)
    off, on = rows
    assert not off["safety"] and off["collisions"] > 0 and off["min_gap_m"] <= 0
    assert on["safety"] and on["collisions"] == 0 and on["min_gap_m"] >= 1.0
    assert on["intervention_pct"] > 0 and off["intervention_pct"] is None


def test_the_stress_progress_total_is_the_steps_the_suite_runs() -> None:
    from dct.loops.stress import stress_steps

    recipe = _blackout_brake(safety={"enabled": True})
    recipe = recipe.model_copy(update={"leader": recipe.leader.model_copy(update={"window_steps": 40})})
    args = dict(conditions=("nominal", "blackout"), safety=(True,), leaders=["stress-brake-20-0", "i80_0400_veh2139"],
                seeds=(0, 1))  # fmt: skip
    seen: list[int] = []
    rows = stress_rows(recipe, make_controller, progress=seen.append, **args)
    assert all(r["collisions"] == 0 for r in rows)  # every episode runs its whole window
    assert stress_steps(recipe, **args) == sum(seen) == 2 * 2 * 2 * 40
    # the suite is its leaders: a recipe's test split does not ride along (nor in the count)
    split = make_recipe(eval={"splits": ["test"]}, leader={"window_steps": 600})
    assert stress_steps(split, ("nominal",), (True,), ["stress-brake-20-0"], (0,)) == 600


def test_the_env_logs_the_cut_only_when_the_layer_is_on() -> None:
    from dct.data.leaders import stress_profile
    from dct.loops.env import EpisodeSpec, VecPlatoonEnv

    spec = [EpisodeSpec(stress_profile("stress-brake-20-0", 0.1), 0)]
    for enabled in (True, False):
        env = VecPlatoonEnv(_blackout_brake(safety={"enabled": enabled}), n_envs=1)
        env.reset(spec)
        arrays = env.step(np.full((1, 5), 3.0)).arrays
        if enabled:
            assert np.isnan(arrays.safety_delta_mps2[0, 0])
            assert np.allclose(arrays.command_mps2[0, 1:] - 3.0, arrays.safety_delta_mps2[0, 1:])
        else:
            assert arrays.safety_delta_mps2 is None and np.all(arrays.command_mps2[0, 1:] == 3.0)


def test_the_env_filters_on_the_true_state_at_the_decision_instant_across_autoresets() -> None:
    # the env reads the observation's radar fields; they must be the state the command is applied in,
    # also right after an autoreset (the new episode's first observation, not the last one's)
    from dct.data.leaders import stress_profile
    from dct.loops.env import EpisodeSpec, VecPlatoonEnv
    from dct.platoon.dynamics import tracking_errors

    recipe = make_recipe(leader={"source": "synthetic", "window_steps": 150}, channel={"model": "ideal"})
    specs = [EpisodeSpec(stress_profile(name, 0.1), 0) for name in ("stress-brake-30-0", "stress-brake-20-0")]
    env = VecPlatoonEnv(recipe, n_envs=2)
    env.reset(specs)
    rng = np.random.default_rng(0)
    resets = cuts = 0
    for _ in range(400):
        command = np.clip(rng.uniform(-3, 3, (2, 5)) + 1.5, -3.0, 3.0)
        gap, _, rel_speed = tracking_errors(env.position, env.speed, recipe.platoon)
        _, delta = filter_command(command, gap[:, 1:], rel_speed[:, 1:], env.speed[:, 1:], env.accel[:, 1:],
                                  recipe.platoon, recipe.safety)  # fmt: skip
        result = env.step(command, next_specs=specs)
        np.testing.assert_array_equal(result.arrays.safety_delta_mps2[:, 1:], delta)
        resets += int(np.sum(result.truncated | result.terminated))
        cuts += int(np.sum(delta < 0))
    assert resets >= 4 and cuts > 100  # the check spans episodes and steps the filter acted on


def test_the_learner_stores_the_proposal_or_the_executed_command_and_pays_for_the_cut() -> None:
    from dct.platoon.safety import learner_transition

    proposed, executed = np.array([[3.0, 1.0]]), np.array([[1.0, 1.0]])
    delta, reward = executed - proposed, np.array([[-0.5, -0.5]])
    action, r = learner_transition(proposed, executed, delta, reward, SafetyConfig(learner_penalty=0.25))
    assert np.array_equal(action, proposed) and np.allclose(r, [[-1.5, -0.5]])
    action, r = learner_transition(proposed, executed, delta, reward,
                                   SafetyConfig(learner_action="executed", learner_penalty=0.0))
    assert np.array_equal(action, executed) and np.array_equal(r, reward)


@pytest.mark.parametrize("name", ["stress-brake-20-0", "stress-brake-20-2", "stress-brake-30-0"])
def test_emergency_brake_leaders_brake_at_the_limit_to_their_target(name: str) -> None:
    from dct.data.leaders import stress_profile

    p = stress_profile(name, 0.1)
    v_to = float(name.rsplit("-", 1)[1])
    assert p.steps == 601 and p.speed_mps[0] == float(name.split("-")[2])
    assert np.isclose(p.accel_mps2.min(), -3.0) and np.isclose(p.speed_mps[-1], v_to)
    assert np.allclose(np.diff(p.speed_mps) / 0.1, p.accel_mps2[:-1])  # accel is what moves the speed


def test_stop_and_go_starts_from_standstill_and_waves_stay_at_highway_speed() -> None:
    from dct.data.leaders import stress_profile

    stop_go, waves = stress_profile("stress-stop-go", 0.1), stress_profile("stress-highway-waves", 0.1)
    assert stop_go.speed_mps[0] == 0.0 and stop_go.speed_mps.max() > 11.9 and np.isclose(stop_go.accel_mps2.min(), -3)
    assert waves.speed_mps.min() > 21.0 and waves.speed_mps.max() <= 30.0
    assert np.all(np.abs(waves.accel_mps2) <= 3.0 + 1e-9)


def test_outage_loses_every_packet_in_its_window_only() -> None:
    from dct.channel.abstract import LossProcess
    from dct.core.recipe import LossConfig

    loss = LossProcess(LossConfig(kind="outage", outage_from_step=5, outage_steps=3))
    rng = np.random.default_rng(0)
    loss.reset(2, 3, rng)
    dark = [bool(loss.sample(rng, k).any()) for k in range(10)]
    assert dark == [False] * 5 + [True] * 3 + [False] * 2
    assert loss.sample(rng, 6)[:, 0, 1].all() and not loss.sample(rng, 6)[:, 1, 1].any()
