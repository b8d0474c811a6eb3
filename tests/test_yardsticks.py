"""The yardsticks: lqr-cacc's Riccati gain and string stability, dmpc-cacc's QP, the preview bound and `dct oracle`."""

from __future__ import annotations

import numpy as np
import orjson
import pytest

from dct.analysis.bound import gap_to_bound, mean_s
from dct.analysis.metrics import string_stability
from dct.controllers.dmpc import prediction_matrices, roll_forward
from dct.controllers.factory import make_controller
from dct.controllers.lqr import (
    dlqr,
    follower_error_model,
    follower_gain,
    platoon_error_model,
)
from dct.controllers.preview import _osqp, _qp, solve_preview
from dct.core.errors import DctError, RecipeError
from dct.data.leaders import LeaderProfile, resolve_profile
from dct.loops.env import EpisodeSpec
from dct.loops.evaluate import drive_batch
from dct.methods import CLASSICAL_ALGOS, METHODS, ORACLES, YARDSTICKS
from dct.platoon.dynamics import step_vehicles
from tests.helpers import make_recipe, refused, registry_is_whole, run_cli

BUNDLED = ["i80_0400_veh2139", "i80_0400_veh2441", "i80_0400_veh368", "i80_0400_veh232", "i80_0400_veh2337",
           "i80_0400_veh348"]  # fmt: skip


def _profiles(window: int, names=BUNDLED) -> list[LeaderProfile]:
    leader = make_recipe().leader
    return [resolve_profile(n, leader, 0.1) for n in names]


def _braking_leader(steps: int = 300) -> LeaderProfile:
    """20 m/s, then a -3 m/s^2 brake to 2 m/s, then steady: the command bounds bind for the followers."""
    speed = np.full(steps, 20.0)
    t0 = 50
    for k in range(t0, steps):
        speed[k] = max(2.0, speed[k - 1] - 0.3)
    accel = np.gradient(speed, 0.1)
    return LeaderProfile("brake", speed, accel, 0.1)


# --------------------------------------------------------------------------- registry
def test_the_yardsticks_are_registry_methods_with_flags():
    assert set(YARDSTICKS) == {"lqr-cacc", "dmpc-cacc", "oracle-lqr", "oracle-preview"}
    assert set(ORACLES) == {"oracle-lqr", "oracle-preview"}
    assert all(not METHODS[m].learns for m in YARDSTICKS) and set(YARDSTICKS) <= set(CLASSICAL_ALGOS)


# --------------------------------------------------------------------------- lqr-cacc
def test_the_gain_solves_the_discrete_riccati_equation():
    recipe = make_recipe(algo={"name": "lqr-cacc"})
    cfg, p = recipe.algo, recipe.platoon
    a, b = follower_error_model(p.dt_s, p.tau_s, p.headway_s, cfg.pred_accel_decay)
    q, r = np.diag([cfg.q_spacing, cfg.q_speed, cfg.q_accel, 0.0]), np.array([[cfg.r_input]])
    k, pm, poles = dlqr(a, b, q, r)
    residual = a.T @ pm @ a - a.T @ pm @ b @ np.linalg.solve(r + b.T @ pm @ b, b.T @ pm @ a) + q - pm
    assert np.abs(residual).max() < 1e-8 * max(1.0, np.abs(pm).max())
    np.testing.assert_allclose(k, np.linalg.solve(r + b.T @ pm @ b, b.T @ pm @ a))
    assert np.max(np.abs(poles)) < 1.0
    np.testing.assert_allclose(follower_gain(cfg, p), k[0])
    # a larger input weight buys a smaller gain on the spacing error (the jerk trade-off)
    softer = recipe.algo.model_copy(update={"r_input": 10 * cfg.r_input})
    assert abs(follower_gain(softer, p)[0]) < abs(k[0, 0])


def test_the_error_model_matches_one_step_of_the_vehicle_model():
    p = make_recipe().platoon
    a, b = follower_error_model(p.dt_s, p.tau_s, p.headway_s, 0.0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        pos = np.array([50.0, 50.0 - 4.5 - rng.uniform(5, 20)])
        speed, accel = rng.uniform(5, 25, 2), rng.uniform(-2, 2, 2)
        u = np.array([accel[0], rng.uniform(-3, 3)])
        gap = pos[0] - pos[1] - p.length_m
        x = np.array([gap - p.standstill_m - p.headway_s * speed[1], speed[0] - speed[1], accel[1], accel[0]])
        pos2, speed2, accel2 = step_vehicles(pos, speed, accel, u, p)
        gap2 = pos2[0] - pos2[1] - p.length_m
        x2 = a @ x + b[:, 0] * u[1]
        np.testing.assert_allclose(x2[:3], [gap2 - p.standstill_m - p.headway_s * speed2[1], speed2[0] - speed2[1],
                                            accel2[1]], atol=1e-12)  # fmt: skip


def test_the_centralised_model_reduces_to_the_follower_model_for_one_follower():
    p = make_recipe().platoon
    a1, b1 = follower_error_model(p.dt_s, p.tau_s, p.headway_s, 0.7)
    am, bm = platoon_error_model(1, p.dt_s, p.tau_s, p.headway_s, 0.7)
    np.testing.assert_allclose(am, a1)
    np.testing.assert_allclose(bm, b1)


def _acceleration_gain(k: np.ndarray, p, omegas: np.ndarray) -> np.ndarray:
    """|a_i / a_{i-1}|(e^{jw}) of one follower under u = -K [e, e_v, a_i, a_{i-1}] (perfect information)."""
    a4, b4 = follower_error_model(p.dt_s, p.tau_s, p.headway_s, 0.0)
    a, b_in = a4[:3, :3], a4[:3, 3]  # the predecessor's acceleration is the input
    b_u = b4[:3, 0]
    a_cl = a - np.outer(b_u, k[:3])
    b_cl = b_in - b_u * k[3]
    c = np.array([0.0, 0.0, 1.0])
    z = np.exp(1j * omegas)
    return np.array([abs(c @ np.linalg.solve(zi * np.eye(3) - a_cl, b_cl)) for zi in z])


def test_lqr_cacc_is_string_stable_for_the_default_weights():
    recipe = make_recipe(algo={"name": "lqr-cacc"})
    k = follower_gain(recipe.algo, recipe.platoon)
    gain = _acceleration_gain(k, recipe.platoon, np.linspace(1e-4, np.pi, 2000))
    assert gain.max() <= 1.0 + 1e-9, gain.max()
    # and along a simulated platoon: the L2 gain from the leader's acceleration to CAV5's is <= 1
    recipe = make_recipe(algo={"name": "lqr-cacc"}, channel={"model": "ideal"})
    (trace,) = drive_batch(recipe, make_controller(recipe), 0, [EpisodeSpec(_profiles(600)[0], 0)])
    a = trace.accel_mps2
    assert np.linalg.norm(a[:, 5]) <= np.linalg.norm(a[:, 0])


def test_a_weight_that_makes_the_riccati_equation_unsolvable_is_a_recipe_error():
    p = make_recipe().platoon
    a, b = follower_error_model(p.dt_s, p.tau_s, p.headway_s, 1.5)  # an unstable, uncontrollable mode
    with pytest.raises(RecipeError, match="Riccati|stable"):
        dlqr(a, b, np.diag([1.0, 1.0, 0.0, 1.0]), np.array([[0.03]]))


# --------------------------------------------------------------------------- dmpc-cacc
def test_the_prediction_matrices_reproduce_the_vehicle_model():
    p = make_recipe().platoon
    h = 12
    phi_dp, gamma_dp, phi_v, gamma_v = prediction_matrices(p.dt_s, p.tau_s, h)
    rng = np.random.default_rng(1)
    u = rng.uniform(-3, 3, h)
    pos, speed, accel = np.array([0.0]), np.array([15.0]), np.array([0.4])
    dps, vs = [], []
    for k in range(h):
        pos, speed, accel = step_vehicles(pos, speed, accel, u[k : k + 1], p)
        dps.append(pos[0])
        vs.append(speed[0])
    x0 = np.array([15.0, 0.4])
    np.testing.assert_allclose(phi_dp @ x0 + gamma_dp @ u, dps, atol=1e-10)
    np.testing.assert_allclose(phi_v @ x0 + gamma_v @ u, vs, atol=1e-10)
    # roll_forward with a plan is the same model
    pp, pv = roll_forward(np.array(0.0), np.array(15.0), np.array(0.4), u, np.array(True), h, p.dt_s, p.tau_s, 0.9)
    np.testing.assert_allclose(pp[1:], dps, atol=1e-10)


def test_the_dmpc_qp_stays_feasible_on_the_bundled_profiles():
    recipe = make_recipe(algo={"name": "dmpc-cacc"}, leader={"source": "ngsim", "profiles": BUNDLED, "window_steps": 600})
    ctl = make_controller(recipe)
    traces = drive_batch(recipe, ctl, 0, [EpisodeSpec(p, 0) for p in _profiles(600)])
    assert ctl.qp_fallbacks == 0
    assert all(len(t.t_s) == 600 and not t.collided.any() for t in traces)
    assert min(np.nanmin(t.gap_m[:, 1:]) for t in traces) > recipe.algo.min_gap_m


@pytest.mark.slow  # two 300-step DMPC episodes with a QP a step, about 10 s CPU
def test_dmpc_kalman_never_reaches_its_acc_fallback_so_tuning_leaves_those_gains_out():
    """In `degraded: kalman` dmpc-cacc drives its QP on every step and its ACC fallback gains act only on a
    QP that OSQP fails, so dct/tune/space.py does not search them there. That holds while the QP stays
    feasible on the hardest stress case: a 30 m/s emergency brake to standstill in a total blackout, where
    the fallback gains, however far apart, leave every step unchanged."""
    from dct.loops.stress import stress_recipe
    from dct.tune import space

    base = make_recipe(algo={"name": "dmpc-cacc", "degraded": "kalman"}, leader={"window_steps": 300})
    recipe = stress_recipe(base, "blackout", True, leaders=["stress-brake-30-0"])
    spec = EpisodeSpec(resolve_profile("stress-brake-30-0", recipe.leader, recipe.platoon.dt_s), 0)
    runs = []
    for kp, kv in ((0.05, 0.1), (1.5, 2.5)):  # the corners of the fallback's search range
        r = recipe.model_copy(update={"algo": recipe.algo.model_copy(update={
            "fallback": recipe.algo.fallback.model_copy(update={"kp": kp, "kv": kv})})})  # fmt: skip
        ctl = make_controller(r)
        (trace,) = drive_batch(r, ctl, 0, [spec])
        assert ctl.qp_solves > 0 and ctl.qp_fallbacks == 0  # the brake makes bounds bind, and OSQP solves them
        assert trace.adjacency.sum() == 0 and not trace.collided.any()  # no packet all along, no collision
        runs.append(trace)
    np.testing.assert_array_equal(runs[0].gap_m, runs[1].gap_m)
    assert not any(".fallback." in p.path for p in space.space_for(recipe.algo))


def test_dmpc_uses_the_broadcast_plan_and_loses_it_with_the_packet():
    recipe = make_recipe(algo={"name": "dmpc-cacc"}, leader={"source": "ngsim", "profiles": BUNDLED[:1]})
    ctl = make_controller(recipe)
    (ideal,) = drive_batch(recipe, ctl, 0, [EpisodeSpec(_profiles(600)[0], 0)])
    lossy = make_recipe(algo={"name": "dmpc-cacc"}, channel={"model": "abstract", "abstract": {
        "loss": {"kind": "bernoulli", "p": 1.0}}})  # fmt: skip
    ctl2 = make_controller(lossy)
    (dead,) = drive_batch(lossy, ctl2, 0, [EpisodeSpec(_profiles(600)[0], 0)])
    assert dead.adjacency.sum() == 0  # no packet, no plan: every follower on its ACC fallback
    assert ideal.adjacency[:, :-1, 1:].sum() > 0


@pytest.mark.parametrize(("field", "value", "match"), [
    ("horizon_steps", 0, "horizon_steps"), ("r_input", 0, "r_input"), ("q_spacing", -1, "q_spacing"),
    ("horizon_steps", 100000, "horizon_steps"),
])  # fmt: skip
def test_bad_dmpc_settings_are_one_line_errors_and_write_nothing(runs_dir, field, value, match):
    refused("eval", "recipes/demo/path-cacc.yaml", "--set", f"algo={{name: dmpc-cacc, {field}: {value}}}",
            "--runs-dir", runs_dir, match=match)  # fmt: skip
    assert not runs_dir.exists() or not any(runs_dir.iterdir())


def test_a_missing_qp_solver_is_a_recipe_error(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_osqp(name, *args, **kwargs):
        if name == "osqp":
            raise ImportError("no osqp")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_osqp)
    with pytest.raises(RecipeError, match="pip install osqp"):
        make_controller(make_recipe(algo={"name": "dmpc-cacc"}))


# --------------------------------------------------------------------------- oracle-preview
def _preview_inputs(profile: LeaderProfile, steps: int, recipe):
    p = recipe.platoon
    speed, _ = profile.window(steps, 0)
    gap = p.standstill_m + p.headway_s * speed[0]
    m = p.n_vehicles - 1
    pos = 100.0 - np.cumsum(np.full(m, gap + p.length_m))
    lead = 100.0 + p.dt_s * np.concatenate([[0.0], np.cumsum(speed[1:])])
    return lead, speed, pos, np.full(m, speed[0]), np.zeros(m)


def test_the_active_set_optimum_equals_osqps_where_the_bounds_bind():
    import scipy.sparse as sp

    recipe = make_recipe(algo={"name": "oracle-preview"})
    lead, speed, pos, v0, a0 = _preview_inputs(_braking_leader(201), 200, recipe)
    sol = solve_preview(recipe.platoon, recipe.algo, lead, speed, pos, v0, a0)
    assert sol.method == "kkt" and sol.iterations > 1  # bounds were active: more than one round
    assert sol.command_mps2.min() <= recipe.platoon.accel_min_mps2 + 1e-9
    aeq, beq, c, d, g, lo, hi = _qp(recipe.platoon, lead, speed, pos, v0, a0, recipe.algo.min_gap_m)
    hess, lin = (2.0 * (c.T @ c)).tocsc(), -2.0 * (c.T @ d)
    z, _ = _osqp(hess, lin, aeq, beq, g, lo, hi, recipe.algo.model_copy(update={"tolerance": 1e-9}), "test")
    r = c @ z - d
    assert sp.issparse(hess)
    np.testing.assert_allclose(sol.mean_s, float(r @ r) / c.shape[0] * 2, rtol=1e-5)


def test_an_infeasible_preview_qp_names_its_episode():
    recipe = make_recipe(algo={"name": "oracle-preview", "min_gap_m": 500.0})
    lead, speed, pos, v0, a0 = _preview_inputs(_profiles(100)[0], 100, recipe)
    with pytest.raises(DctError, match="veh2139.*not solved|no bound"):
        solve_preview(recipe.platoon, recipe.algo, lead, speed, pos, v0, a0, "i80_0400_veh2139 (seed 0)")


@pytest.mark.slow
def test_the_preview_bound_is_below_every_method_on_every_episode():
    """On the same short episodes (lossy channel), no controller's all-CAV S_i beats the preview optimum."""
    channel = {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 0.2},
                                                 "delay": {"kind": "uniform", "low_ms": 10, "high_ms": 150}}}  # fmt: skip
    profiles = _profiles(300, BUNDLED[:2]) + [_braking_leader(700)]
    specs = [EpisodeSpec(p, 0) for p in profiles]
    scores = {}
    for name in CLASSICAL_ALGOS:
        recipe = make_recipe(algo={"name": name}, channel=channel, leader={"window_steps": 300})
        traces = drive_batch(recipe, make_controller(recipe), 3, specs)
        scores[name] = [float(np.mean(string_stability(t.spacing_error_m, t.speed_mps))) for t in traces]
    bound = np.array(scores.pop("oracle-preview"))
    for name, s in scores.items():
        assert np.all(bound <= np.array(s) + 1e-9), (name, bound, s)
    assert np.all(bound < np.array(scores["oracle-lqr"]))


# --------------------------------------------------------------------------- dct oracle
SMALL_EVAL = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.splits=[]", "--set", "leader.window_steps=150"]


def test_dct_oracle_records_both_references_as_runs(runs_dir):
    res = run_cli("oracle", "recipes/quickstart-dct.yaml", *SMALL_EVAL, "--runs-dir", runs_dir)
    assert res.exit_code == 0, res.output
    runs = sorted(p for p in runs_dir.iterdir() if p.is_dir())
    assert len(runs) == 2
    info = {orjson.loads((p / "run.json").read_bytes())["recipe"]: p for p in runs}
    preview = orjson.loads((info["quickstart-dct-oracle-preview"] / "metrics.json").read_bytes())
    lqr = orjson.loads((info["quickstart-dct-oracle-lqr"] / "metrics.json").read_bytes())
    for p in runs:
        assert orjson.loads((p / "run.json").read_bytes())["tags"]["oracle_for"] == "quickstart-dct"
    (episode,) = preview["oracle"]["episodes"]
    assert episode["profile"] == "i80_0400_veh2139"
    # the logged run reproduces the QP's objective, and it is below the causal centralised LQR
    assert mean_s(preview, "train") == pytest.approx(episode["qp_mean_s"], rel=1e-6)
    assert mean_s(preview, "train") < mean_s(lqr, "train")
    assert "gap to bound" in " ".join(res.output.split())


def test_dct_oracle_refuses_an_unknown_reference_and_writes_nothing(runs_dir):
    refused("oracle", "recipes/quickstart-dct.yaml", "--only", "oracle-magic", "--runs-dir", runs_dir, match="oracle-magic")
    registry_is_whole(runs_dir)
    assert not runs_dir.exists() or not any(runs_dir.iterdir())


def test_the_gap_to_the_bound():
    assert gap_to_bound(0.11, 0.1) == pytest.approx(0.1)
    assert gap_to_bound(None, 0.1) is None and gap_to_bound(0.1, None) is None
    metrics = {"metrics": {"string_stability": {"mean": [0.2, 0.1, 0.0]}}, "splits": {}}
    assert mean_s(metrics, "train") == pytest.approx(0.1)
    assert mean_s(metrics, "train", first_cav=2) == pytest.approx(0.05)
    assert mean_s(metrics, "test") is None


# --------------------------------------------------------------------------- dct yardsticks
def test_dct_yardsticks_tabulates_every_contender_beside_the_bound_and_reuses_its_runs(runs_dir, tmp_path):
    from dct.registry import list_runs

    out = tmp_path / "page"
    args = ("yardsticks", "recipes/quickstart-dct.yaml", "--with", "recipes/tuned/quickstart-path-cacc.yaml",
            "--set", "eval.profiles=[i80_0400_veh2139, i80_0400_veh232]", "--set", "eval.splits=[]",
            "--set", "leader.window_steps=120", "--runs-dir", runs_dir, "--out", out, "-q")  # fmt: skip
    res = run_cli(*args)
    assert res.exit_code == 0, res.output
    records = orjson.loads((out / "records.json").read_bytes())
    rows = {r["method"]: r for r in records}
    assert set(rows) == {"lqr-cacc", "dmpc-cacc", "oracle-lqr", "oracle-preview", "path-cacc"}
    bound = rows["oracle-preview"]["splits"]["train"]["s_all"]
    for r in records:
        assert r["splits"]["train"]["s_all"] >= bound - 1e-12
    # one cell re-derived from its run's metrics.json: PATH's all-CAV mean and its gap to the bound
    (path_run,) = rows["path-cacc"]["run_ids"]
    metrics = orjson.loads((runs_dir / path_run / "metrics.json").read_bytes())
    s = mean_s(metrics, "train")
    assert rows["path-cacc"]["splits"]["train"]["s_all"] == pytest.approx(s)
    assert rows["path-cacc"]["splits"]["train"]["gap_to_bound"] == pytest.approx(gap_to_bound(s, bound))
    page = (out / "README.md").read_text()
    assert "dct yardsticks recipes/quickstart-dct.yaml" in page and "CAV2–5" in page and "secondary" in page
    assert (out / "gap_to_bound.png").stat().st_size > 0
    before = len(list_runs(runs_dir))
    assert run_cli(*args).exit_code == 0
    assert len(list_runs(runs_dir)) == before  # every evaluation came from the registry


def test_dct_yardsticks_refuses_a_learning_recipe_and_writes_nothing(runs_dir, tmp_path):
    refused("yardsticks", "recipes/quickstart-dct.yaml", "--with", "recipes/quickstart-dct.yaml", "--runs-dir", runs_dir,
            "--out", tmp_path / "x", match="--policy")  # fmt: skip
    assert not (tmp_path / "x").exists()
    assert not runs_dir.exists() or not any(runs_dir.iterdir())


def test_dct_methods_lists_the_registry_with_kinds():
    res = run_cli("methods", "--json")
    assert res.exit_code == 0
    rows = [orjson.loads(line) for line in res.output.splitlines() if line.strip().startswith("{")]
    kinds = {r["name"]: r["kind"] for r in rows}
    assert set(kinds) == set(METHODS)
    assert kinds["lqr-cacc"] == kinds["dmpc-cacc"] == "yardstick" and kinds["oracle-preview"] == "oracle"
    assert "dct methods" in " ".join(run_cli("eval", "--help").output.split())


def test_dct_methods_names_each_default_degraded_mode():
    rows = [orjson.loads(line) for line in run_cli("methods", "--json").output.splitlines()
            if line.strip().startswith("{")]  # fmt: skip
    degraded = {r["name"]: r["degraded"] for r in rows if r["degraded"] is not None}
    # the CACCs with the switch; the yardsticks keep the ACC fallback their pages were measured on
    assert degraded == {"path-cacc": "kalman", "ploeg-cacc": "kalman", "dwoc": "kalman", "lqr-cacc": "acc",
                        "dmpc-cacc": "acc"}
    for name, mode in degraded.items():  # what a recipe naming only the method drives
        assert make_recipe(algo={"name": name}).algo.degraded == mode
    table = " ".join(run_cli("methods").output.split())
    assert "degraded" in table and "kalman" in table
