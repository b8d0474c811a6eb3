"""The oracles under heterogeneous lags (platoon.tau_range_s): they plan with each follower's lag of the
episode, so the preview plan stays a bound and oracle-lqr the centralised optimum of the platoon it drives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import orjson
import pytest

from dct.analysis.metrics import string_stability
from dct.controllers.factory import make_controller
from dct.controllers.lqr import platoon_error_model, platoon_gain
from dct.controllers.preview import solve_preview
from dct.core.errors import DctError
from dct.core.recipe import load_recipe
from dct.data.leaders import resolve_profile
from dct.loops.env import EpisodeSpec
from dct.loops.evaluate import drive_batch
from tests.helpers import make_recipe, run_cli

REPO = Path(__file__).resolve().parents[1]
LAG_REGIME = REPO / "recipes" / "regimes" / "lag-0.2-0.8.yaml"
PROFILES = ["i80_0400_veh2139", "i80_0400_veh2441"]
STEPS = 200


def _lag_recipe(algo: str, tau_range=None):
    """The lag regime (its channel, its 0.2-0.8 s lags) on short windows, with `algo` at its defaults."""
    sets = [f"algo={algo}", f"leader.window_steps={STEPS}"]
    if tau_range is not None:
        sets.append(f"platoon.tau_range_s={tau_range}")
    return load_recipe(LAG_REGIME, sets)


def _scores(recipe, env_seed: int = 5) -> tuple[list[float], object]:
    """Each episode's all-CAV mean S_i and the controller that drove them."""
    specs = [EpisodeSpec(resolve_profile(n, recipe.leader, recipe.platoon.dt_s), 0) for n in PROFILES]
    controller = make_controller(recipe)
    traces = drive_batch(recipe, controller, env_seed, specs)
    return [float(np.mean(string_stability(t.spacing_error_m, t.speed_mps))) for t in traces], controller


def test_under_heterogeneous_lags_the_preview_plan_is_below_lqr_cacc_and_is_followed():
    bound, preview = _scores(_lag_recipe("oracle-preview"))
    lqr, _ = _scores(_lag_recipe("lqr-cacc"))
    central, _ = _scores(_lag_recipe("oracle-lqr"))
    assert np.all(np.array(bound) <= np.array(lqr) + 1e-9), (bound, lqr)
    assert np.all(np.array(bound) <= np.array(central) + 1e-9), (bound, central)
    # the environment drove the plan's own model: the logged S_i is the QP's objective
    np.testing.assert_allclose(bound, [s.mean_s for s in preview.solutions], rtol=1e-6)


def test_under_heterogeneous_lags_oracle_lqr_gets_each_platoons_own_gain():
    recipe = _lag_recipe("oracle-lqr")
    specs = [EpisodeSpec(resolve_profile(n, recipe.leader, recipe.platoon.dt_s), 0) for n in PROFILES]
    controller = make_controller(recipe)
    drive_batch(recipe, controller, 5, specs)
    assert controller._gains is not None and controller._gains.shape[0] == len(PROFILES)
    assert not np.allclose(controller._gains[0], controller._gains[1])  # two platoons, two lag draws
    assert not np.allclose(controller._gains[0], controller.gain)  # not the nominal tau_s model


def test_with_every_lag_equal_the_oracles_are_unchanged():
    nominal, _ = _scores(_lag_recipe("oracle-preview", "null"))
    equal, _ = _scores(_lag_recipe("oracle-preview", "[0.5,0.5]"))
    assert equal == nominal
    nominal, _ = _scores(_lag_recipe("oracle-lqr", "null"))
    equal, _ = _scores(_lag_recipe("oracle-lqr", "[0.5,0.5]"))
    assert equal == nominal
    # and directly: a lag vector of tau_s everywhere is the plain model, bit for bit
    recipe = make_recipe(algo={"name": "oracle-preview"}, platoon={"n_vehicles": 3})
    p, m = recipe.platoon, 2
    speed, _ = resolve_profile(PROFILES[0], recipe.leader, p.dt_s).window(120, 0)
    gap = p.standstill_m + p.headway_s * speed[0]
    pos = 100.0 - np.cumsum(np.full(m, gap + p.length_m))
    lead = 100.0 + p.dt_s * np.concatenate([[0.0], np.cumsum(speed[1:])])
    args = (p, recipe.algo, lead, speed, pos, np.full(m, speed[0]), np.zeros(m))
    plain, same = solve_preview(*args), solve_preview(*args, tau_s=np.full(m, p.tau_s))
    assert np.array_equal(plain.command_mps2, same.command_mps2) and plain.mean_s == same.mean_s
    other = solve_preview(*args, tau_s=np.array([0.2, 0.8]))
    assert not np.allclose(other.command_mps2, plain.command_mps2)
    lqr = make_recipe(algo={"name": "oracle-lqr"}, platoon={"n_vehicles": 3})
    assert np.array_equal(platoon_gain(lqr.algo, lqr.platoon, np.full(m, p.tau_s)), platoon_gain(lqr.algo, lqr.platoon))


def test_the_platoon_model_takes_each_followers_lag():
    a, b = platoon_error_model(2, 0.1, np.array([0.2, 0.8]), 1.0, 0.9)
    assert a[2, 2] == pytest.approx(1 - 0.1 / 0.2) and b[2, 0] == pytest.approx(0.1 / 0.2)
    assert a[5, 5] == pytest.approx(1 - 0.1 / 0.8) and b[5, 1] == pytest.approx(0.1 / 0.8)


def test_a_lag_vector_of_the_wrong_length_is_refused():
    recipe = make_recipe(algo={"name": "oracle-preview"}, platoon={"n_vehicles": 3})
    with pytest.raises(DctError, match="lags for 2 followers"):
        solve_preview(recipe.platoon, recipe.algo, np.zeros(11), np.ones(11), np.array([-10.0, -20.0]),
                      np.ones(2), np.zeros(2), tau_s=np.ones(3))  # fmt: skip


def test_dct_oracle_on_the_lag_regime_records_a_plan_the_log_reproduces(runs_dir):
    """Through dct oracle (the eval loop's DecisionTimer in between): the QP objective of every episode is
    what the environment logged, so the run is reported as a bound."""
    res = run_cli("oracle", LAG_REGIME, "--only", "oracle-preview", "--set", f"eval.profiles=[{PROFILES[0]}]",
                  "--set", "eval.splits=[]", "--set", "leader.window_steps=150", "--runs-dir", runs_dir)  # fmt: skip
    assert res.exit_code == 0, res.output
    (run,) = [p for p in runs_dir.iterdir() if p.is_dir()]
    metrics = orjson.loads((run / "metrics.json").read_bytes())
    (episode,) = metrics["oracle"]["episodes"]
    logged = np.mean([v for v in metrics["per_episode"][0]["metrics"]["string_stability"] if v is not None])
    assert logged == pytest.approx(episode["qp_mean_s"], rel=1e-6)
