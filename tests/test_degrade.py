"""Graceful degradation: the radar Kalman filter, dCACC, the CACCs' switch rule and the blackout suite."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dct.controllers import kalman
from dct.controllers.acc import acc_law
from dct.controllers.dcacc import ploeg_law
from dct.controllers.factory import make_controller
from dct.controllers.lqr import lqr_law
from dct.core.errors import RecipeError
from dct.core.recipe import KalmanConfig
from dct.loops.blackout import BLACKOUT_CASES, blackout_recipe, reconverge_s
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.platoon.dynamics import desired_gap_m
from dct.platoon.observe import A, Observation
from tests.helpers import constant_leader, make_recipe
from tests.test_cli import dct
from tests.test_controllers import NGSIM, rollout


def _radar_obs(step: int, gap: np.ndarray, rel: np.ndarray, own_accel: np.ndarray) -> Observation:
    """An Observation of E envs x 2 vehicles carrying only what the filter reads (radar, own acceleration)."""
    e = len(gap)
    nan = np.full((e, 1), np.nan)
    return Observation(
        step=np.full(e, step), position_m=np.zeros((e, 2)), speed_mps=np.zeros((e, 2)),
        accel_mps2=np.hstack([nan, own_accel[:, None]]), last_command_mps2=np.zeros((e, 2)),
        radar_gap_m=np.hstack([nan, gap[:, None]]), radar_rel_speed_mps=np.hstack([nan, rel[:, None]]),
        held=np.full((e, 2, 2, 4), np.nan), age_ms=np.full((e, 2, 2), np.nan), available=np.zeros((e, 2, 2), bool),
    )


def _sinusoid_run(cfg: KalmanConfig, seconds: float = 40.0, dt: float = 0.01, noise: float = 0.0, seed: int = 0):
    """Predecessor acceleration 1.0 sin(0.5 t) (follower: 0.4 sin(0.3 t)), exact kinematics at dt; the filter
    samples the radar every 0.1 s. Returns (t, true a_{i-1}, estimate) at the control instants."""
    rng = np.random.default_rng(seed)
    est = kalman.PredecessorAccelEstimator(cfg, 0.1)
    est.reset(2, 2)
    gap, rel, ts, truth, out = 20.0, 0.0, [], [], []
    every = int(round(0.1 / dt))
    for k in range(int(seconds / dt)):
        t = k * dt
        a_pred, a_own = np.sin(0.5 * t), 0.4 * np.sin(0.3 * t)
        if k % every == 0:
            z_gap = np.array([gap, gap]) + noise * rng.standard_normal(2)
            z_rel = np.array([rel, rel]) + noise * rng.standard_normal(2)
            a_hat = est.estimate(_radar_obs(k // every, z_gap, z_rel, np.array([a_own, a_own])))
            ts.append(t), truth.append(a_pred), out.append(a_hat[:, 0])
        gap += rel * dt + 0.5 * (a_pred - a_own) * dt**2
        rel += (a_pred - a_own) * dt
    return np.array(ts), np.array(truth), np.array(out)


def test_kalman_estimate_converges_to_a_sinusoidal_predecessor_acceleration():
    cfg = KalmanConfig()
    t, truth, est = _sinusoid_run(cfg)
    assert abs(est[0, 0]) < 1e-12  # it starts knowing nothing of the acceleration
    late = t > 10.0
    rms = np.sqrt(np.mean((est[late, 0] - truth[late]) ** 2))
    assert rms < 0.1  # amplitude 1 m/s²: within 10 % once converged
    np.testing.assert_array_equal(est[:, 0], est[:, 1])  # the envs are filtered independently and alike
    # with radar noise it still tracks, less closely
    _, truth_n, est_n = _sinusoid_run(cfg, noise=0.05)
    assert np.sqrt(np.mean((est_n[late, 0] - truth_n[late]) ** 2)) < 0.35


def test_kalman_repeated_step_is_idempotent_and_a_new_episode_restarts():
    est = kalman.PredecessorAccelEstimator(KalmanConfig(), 0.1)
    est.reset(1, 2)
    one = np.ones(1)
    for k in range(20):
        a = est.estimate(_radar_obs(k, 20.0 + 0.01 * k**2 * one, 0.2 * k * one, 0 * one))
    again = est.estimate(_radar_obs(19, 20.0 + 0.01 * 19**2 * one, 0.2 * 19 * one, 0 * one))
    np.testing.assert_array_equal(a, again)
    assert a[0, 0] > 0.5  # Δv grows 2 m/s² ... the filter sees a braking-free accelerating predecessor
    assert est.estimate(_radar_obs(0, 20.0 * one, 0 * one, 0 * one))[0, 0] == 0.0  # step went back: restart


def test_kalman_update_shrinks_the_covariance_and_pure_functions_batch():
    f, b, q = kalman.singer_model(0.1, 2.0, 1.0)
    r = kalman.measurement_cov(0.1, 0.1)
    x, p = kalman.kf_init(np.zeros((4, 3, 2)), r)
    xp, pp = kalman.kf_predict(x, p, f, b, np.zeros((4, 3)), q)
    xu, pu = kalman.kf_update(xp, pp, np.ones((4, 3, 2)), r)
    assert xu.shape == (4, 3, 3) and pu.shape == (4, 3, 3, 3)
    assert np.all(np.trace(pu, axis1=-2, axis2=-1) < np.trace(pp, axis1=-2, axis2=-1))
    np.testing.assert_allclose(pu, np.swapaxes(pu, -1, -2))


def _lqr_state(obs: Observation, pred_accel: np.ndarray, platoon) -> np.ndarray:
    """lqr-cacc's error state [e, e_v, a_i, a_{i-1}] (E, M, 4) with the given predecessor acceleration."""
    gap_err = obs.radar_gap_m[:, 1:] - desired_gap_m(obs.speed_mps[:, 1:], platoon)
    return np.stack([gap_err, obs.radar_rel_speed_mps[:, 1:], obs.accel_mps2[:, 1:], pred_accel], axis=-1)


def _fresh_obs(algo: dict):
    r = make_recipe(algo=algo)
    trace = rollout(r, NGSIM, steps=30)
    return r, trace[-1][0]


@pytest.mark.parametrize("algo", ["ploeg-cacc", "path-cacc", "lqr-cacc", "dmpc-cacc"])
def test_switch_flips_exactly_when_the_held_sample_is_older_than_max_age(algo):
    max_age = 250.0
    r, obs = _fresh_obs({"name": algo, "max_age_ms": max_age, "degraded": "kalman"})
    ctl = make_controller(r)
    ctl.reset(1, obs.n_vehicles)

    def act(age_ms: float, step: int):
        age = np.full_like(obs.age_ms, age_ms)
        return ctl.act(replace(obs, age_ms=age, step=np.full_like(obs.step, step)))

    u_fresh, adj_fresh = act(max_age, 30)  # exactly max_age_ms: still fresh
    u_stale, adj_stale = act(np.nextafter(max_age, np.inf), 31)
    a_hat = ctl.estimator.x[..., kalman.ACCEL].copy()  # the estimate the stale step used
    u_back, adj_back = act(max_age, 32)
    for r_ in range(1, obs.n_vehicles):
        assert adj_fresh[0, r_ - 1, r_] == 1 and adj_back[0, r_ - 1, r_] == 1
        assert adj_stale[0, r_ - 1, r_] == 0
    assert adj_stale.sum() == 0
    # stale: the Kalman law, not ACC and not the V2V law
    if algo == "ploeg-cacc":
        np.testing.assert_allclose(u_stale, ploeg_law(obs, r.algo.kp, r.algo.kd, a_hat, r.platoon))
        np.testing.assert_allclose(u_fresh, ploeg_law(obs, r.algo.kp, r.algo.kd,
                                                      obs.from_sender(-1)[0][..., A], r.platoon))
    if algo == "lqr-cacc":  # its own gain, a_{i-1} the V2V sample when fresh, the estimate when stale
        np.testing.assert_allclose(u_stale, lqr_law(ctl.gain, _lqr_state(obs, a_hat, r.platoon)))
        np.testing.assert_allclose(u_fresh, lqr_law(ctl.gain, _lqr_state(obs, obs.from_sender(-1)[0][..., A], r.platoon)))
    assert not np.allclose(u_stale, u_fresh)
    np.testing.assert_allclose(u_back, u_fresh)


@pytest.mark.parametrize("mode", ["acc", "kalman"])
@pytest.mark.parametrize("algo", ["ploeg-cacc", "lqr-cacc"])
def test_one_law_per_follower_when_some_samples_are_fresh_and_some_stale(algo, mode):
    """In one step, followers 2 and 4 hold a stale sample: kalman mode runs the law on the estimate there
    and on the V2V sample elsewhere; acc mode drives the ACC fallback there; bit for bit."""
    r, obs = _fresh_obs({"name": algo, "degraded": mode})
    ctl = make_controller(r)
    ctl.reset(1, obs.n_vehicles)
    age = obs.age_ms.copy()
    stale_receivers = [2, 4]
    for rcv in stale_receivers:
        age[:, rcv - 1, rcv] = np.inf
    mixed = replace(obs, age_ms=age)
    u, adj = ctl.act(mixed)
    ok = np.ones((1, obs.n_vehicles - 1), dtype=bool)
    ok[:, [rcv - 1 for rcv in stale_receivers]] = False
    v2v = obs.from_sender(-1)[0][..., A]

    def law(a_pred):
        if algo == "lqr-cacc":
            return lqr_law(ctl.gain, _lqr_state(obs, a_pred, r.platoon))
        return ploeg_law(obs, r.algo.kp, r.algo.kd, a_pred, r.platoon)

    if mode == "kalman":
        expected = law(np.where(ok, v2v, ctl.estimator.x[..., kalman.ACCEL]))
    else:
        expected = np.where(ok, law(v2v), acc_law(obs, r.algo.fallback, r.platoon))
    np.testing.assert_array_equal(u, expected)
    assert not np.allclose(u, law(v2v))  # the stale followers do drive something else
    np.testing.assert_array_equal(adj[0, np.arange(obs.n_vehicles - 1), np.arange(1, obs.n_vehicles)], ok[0])


def test_degraded_acc_is_the_acc_fallback_and_kalman_is_dcacc_in_a_blackout():
    blackout = {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 1.0}}}
    acc = make_recipe(algo={"name": "ploeg-cacc", "degraded": "acc"}, channel=blackout)
    obs, u, *_ = rollout(acc, NGSIM, steps=50)[-1]
    np.testing.assert_allclose(u, acc_law(obs, acc.algo.fallback, acc.platoon))
    # in a blackout Ploeg CACC's kalman mode drives exactly dCACC with the same gains and filter
    gains = {"kp": 0.4, "kd": 0.9, "kalman": {"jerk_std_mps3": 3.0}}
    ploeg = rollout(make_recipe(algo={"name": "ploeg-cacc", "degraded": "kalman", **gains}, channel=blackout), NGSIM, 200)
    dcacc = rollout(make_recipe(algo={"name": "dcacc", **gains}, channel=blackout), NGSIM, 200)
    np.testing.assert_array_equal(np.array([u for _, u, *_ in ploeg]), np.array([u for _, u, *_ in dcacc]))
    assert not np.allclose(ploeg[-1][1], acc_law(ploeg[-1][0], acc.algo.fallback, acc.platoon))


def test_dcacc_follows_without_v2v():
    r = make_recipe(algo={"name": "dcacc"})
    trace = rollout(r, constant_leader(), steps=200)
    assert all(adj.sum() == 0 for _, _, adj, _ in trace)
    errs = np.array([res.arrays.spacing_error_m[0, 1:] for *_, res in trace])
    assert np.abs(errs[-1]).max() < 0.5


@pytest.mark.parametrize("bad", ["algo.kalman.gap_std_m=-1", "algo.kalman.jerk_std_mps3=0",
                                 "algo.kalman.maneuver_time_s=-2", "algo.degraded=radar"])
def test_bad_degraded_settings_are_recipe_errors_and_exit_2(bad, runs_dir):
    from dct.core.recipe import apply_overrides, recipe_from_dict

    algo = "dcacc" if "kalman" in bad else "path-cacc"
    with pytest.raises(RecipeError):
        recipe_from_dict(apply_overrides({"name": "t", "algo": {"name": algo}}, [bad]))
    res = dct("eval", "recipes/demo/path-cacc.yaml", "--set", f"algo.name={algo}", "--set", bad, code=2)
    assert len(res.output.strip().splitlines()) == 1 and "Traceback" not in res.output
    assert not runs_dir.exists() or not any(runs_dir.iterdir())


def test_reconverge_time_counts_from_the_outage_end():
    on = np.zeros((100, 2))
    on[:, 0] = 1.0  # radio-on RMS 1 m: tolerance 0.15 m
    off = on.copy()
    off[50:70, 1] = 0.5  # away until step 69
    assert reconverge_s(off, on, 50, 0.1) == pytest.approx(2.0)
    assert reconverge_s(on, on, 50, 0.1) == 0.0
    off[:, 1] = 0.5  # never back
    assert reconverge_s(off, on, 50, 0.1) is None


def test_blackout_cases_impair_only_the_loss():
    r = make_recipe(algo={"name": "dcacc"}, sim={"backend": "numpy"})
    total = blackout_recipe(r, "total", "brake")
    assert total.channel.impair.loss.kind == "bernoulli" and total.channel.impair.loss.p == 1.0
    assert total.eval.profiles == ["stress-brake-20-2"] and total.eval.seeds == [0, 1, 2]
    outage = blackout_recipe(r, "outage-5s", "test")
    assert outage.channel.impair.loss.outage_steps == 50 and outage.eval.splits == ["test"]
    assert blackout_recipe(r, "outage-5s", "test", radio_on=True).channel.impair.loss.outage_steps == 0
    assert set(BLACKOUT_CASES) == {"total", "brake-blackout", "outage-5s", "loss50", "loss90"}


def test_stress_blackout_prints_the_table_against_the_reference(runs_dir, tmp_path):
    out = tmp_path / "blackout.json"
    res = dct("stress", "recipes/paper/tuned/path-cacc.yaml", "--blackout", "--case", "total", "--episodes", "brake",
              "--set", "eval.seeds=[0]", "--out", str(out), "-q")
    assert "dct stress --blackout" in res.output
    rows = json.loads(out.read_text())
    assert [r["method"] for r in rows] == ["reference paper-acc-tuned", "paper-path-cacc-tuned"]
    assert [r["sensors"] for r in rows] == ["radar", "radar + V2V"]  # every line says which method has the radio
    assert rows[0]["ratio"]["s_i"] == 1.0 and rows[1]["ratio"]["s_i"] == rows[1]["s_i"] / rows[0]["s_i"]
    assert [r["reference"] for r in rows] == [True, False] and "command" not in rows[0]
    # the command that remakes the line, as the results page lists it (no --out, no -q)
    assert rows[1]["command"] == ("dct stress recipes/paper/tuned/path-cacc.yaml --blackout --set 'eval.seeds=[0]' "
                                  "--case total --episodes brake")
    assert all(r["episodes"] == 3 for r in rows)  # the brake set's three channel seeds, whatever the recipe says
    assert not runs_dir.exists() or not list(runs_dir.iterdir())
    lines = dct("stress", "recipes/paper/tuned/path-cacc.yaml", "--blackout", "--reference", "nope.yaml", code=2).output
    assert len(lines.strip().splitlines()) == 1 and "nope.yaml" in lines
    lines = dct("stress", "recipes/paper/tuned/path-cacc.yaml", "--blackout", "--seed", "3", code=2).output
    assert len(lines.strip().splitlines()) == 1 and "--blackout" in lines


def test_a_study_tunes_only_the_degraded_mode_the_recipe_drives():
    from dct.tune.space import SPACES, space_for

    acc = {p.path for p in space_for(make_recipe(algo={"name": "path-cacc", "degraded": "acc"}).algo)}
    kal = {p.path for p in space_for(make_recipe(algo={"name": "path-cacc", "degraded": "kalman"}).algo)}
    assert "algo.fallback.kp" in acc and not any(".kalman." in p for p in acc)
    assert "algo.kalman.jerk_std_mps3" in kal and not any(".fallback." in p for p in kal)
    assert acc | kal == {p.path for p in SPACES["path-cacc"]}
    assert space_for(make_recipe(algo={"name": "dcacc"}).algo) == SPACES["dcacc"]


@pytest.mark.parametrize(("loss", "match"), [
    ("{kind: outage, outage_from_step: 600, outage_steps: 50}", "outage_from_step (600) is not inside the episode"),
    ("{kind: outage, outage_from_step: 100, outage_steps: -5}", "outage_steps: Input should be greater than or equal to 0"),
    ("{kind: outage, outage_from_step: -1, outage_steps: 5}", "outage_from_step: Input should be greater than or equal to 0"),
    ("{kind: bernoulli, p: 1.5}", "p: Input should be less than or equal to 1"),
])
def test_an_outage_past_the_episode_or_negative_is_one_line_exit_2(loss, match, runs_dir):
    for where in ("channel.impair.loss", "channel.abstract.loss"):
        setting = ["--set", f"{where}={loss}", "--set", "leader.window_steps=600"]
        res = dct("eval", "recipes/demo/path-cacc.yaml", *setting, code=2)
        assert len(res.output.strip().splitlines()) == 1 and match in res.output and where in res.output, res.output
    assert not runs_dir.exists() or not any(runs_dir.iterdir())
    ok = blackout_recipe(make_recipe(algo={"name": "dcacc"}, leader={"window_steps": 600}), "outage-5s", "test")
    assert ok.channel.impair.loss.outage_from_step == 200  # the suite's own outage is inside its episodes


# each classical method as it degrades when shipped: its tuned gains (yardsticks: defaults) and its kalman
# degraded mode, the default (the shipped PATH and DWOC recipes pin acc, the mode their gains were tuned with)
AS_DEGRADED = {
    "acc": ("recipes/paper/tuned/acc.yaml", []),
    "path-cacc": ("recipes/paper/tuned/path-cacc.yaml", ["algo.degraded=kalman"]),
    "ploeg-cacc": ("recipes/paper/tuned/ploeg-cacc-kalman.yaml", []),
    "dwoc": ("recipes/paper/tuned/dwoc.yaml", ["algo.degraded=kalman"]),
    "dcacc": ("recipes/paper/tuned/dcacc.yaml", []),
    "lqr-cacc": ("recipes/paper/lqr-cacc.yaml", []),
    "dmpc-cacc": ("recipes/paper/dmpc-cacc.yaml", []),
}
LEARNERS = ("dct-marl", "dec-marl", "d3pg", "leb-marl")
ONE_BRAKE = ("eval.seeds=[0]",)  # one profile: the emergency brake (20 -> 2 m/s from 15 s), channel seed 0


def _outage_controller(method: str):
    """(recipe, make_controller) of a method after a 5 s outage: a classical one's AS_DEGRADED recipe, a
    learner's recommended policy (seed 0) on its own recipe."""
    from dct.core.recipe import load_recipe
    from dct.policies.catalog import recommended_policies
    from dct.policies.load import load_shipped_controller, policy_recipe

    if method in AS_DEGRADED:
        path, overrides = AS_DEGRADED[method]
        return load_recipe(path, overrides), make_controller
    policy = recommended_policies()[method][0]
    return policy_recipe(policy)[0], lambda r: load_shipped_controller(policy, r)


def test_the_reconverge_test_covers_every_method_that_uses_the_radio():
    from dct.methods import METHODS

    assert set(AS_DEGRADED) | set(LEARNERS) == {m.name for m in METHODS.values() if not m.oracle}


@pytest.mark.parametrize("method", [
    "ploeg-cacc",  # the fast subset keeps the one whose gains were retuned for it
    *(pytest.param(m, marks=pytest.mark.slow) for m in AS_DEGRADED if m != "ploeg-cacc"),
    *(pytest.param(m, marks=pytest.mark.slow) for m in LEARNERS if m != "leb-marl"),
    pytest.param("leb-marl", marks=[pytest.mark.slow, pytest.mark.xfail(
        strict=True, reason="the paper's LEB-MARL (1M, no radar, no sample ages) is still away at the episode's end")]),
])
def test_every_method_is_back_within_10_s_of_a_5_s_outage(method):
    from dct.loops.blackout import outage_reconverge_s

    recipe, make = _outage_controller(method)
    (seconds,) = outage_reconverge_s(recipe, make, "brake", narrow=ONE_BRAKE)
    assert seconds is not None and seconds <= 10.0, seconds


_BLACKOUT = {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 1.0}}}
_LOSSY = {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 0.5}}}


@pytest.mark.parametrize("algo", ["lqr-cacc", "dmpc-cacc"])
def test_lqr_and_dmpc_kalman_mode_differs_from_acc_and_tracks_in_a_total_blackout(algo):
    acc = make_recipe(algo={"name": algo, "degraded": "acc"}, channel=_BLACKOUT)
    acc_trace = rollout(acc, NGSIM, steps=300)
    obs, u, *_ = acc_trace[-1]
    np.testing.assert_allclose(u, acc_law(obs, acc.algo.fallback, acc.platoon))  # acc mode: the fallback law
    r = make_recipe(algo={"name": algo, "degraded": "kalman"}, channel=_BLACKOUT)
    ctl = make_controller(r)
    env_trace, est = [], []
    env = VecPlatoonEnv(r, n_envs=1)
    obs = env.reset([EpisodeSpec(NGSIM, 0)])
    ctl.reset(1, env.N)
    for _ in range(300):
        u, adj = ctl.act(obs)
        assert adj.sum() == 0  # nothing is received, nothing is used
        est.append((ctl.estimator.x[0, :, kalman.ACCEL].copy(), obs.accel_mps2[0, :-1].copy()))
        res = env.step(u, adj)
        env_trace.append((u, res))
        obs = res.obs
    u_kalman = np.array([u[0] for u, _ in env_trace])
    u_acc = np.array([u[0] for _, u, *_ in acc_trace])
    assert np.abs(u_kalman - u_acc).max() > 0.05  # the mode drives a different law
    # the estimate follows each follower's true predecessor acceleration once converged (5 s on)
    a_hat, truth = np.array([e for e, _ in est])[50:], np.array([t for _, t in est])[50:]
    assert np.sqrt(np.mean((a_hat - truth) ** 2)) < 0.15 * np.sqrt(np.mean(truth**2)) + 0.02
    gaps = np.array([res.arrays.gap_m[0, 1:] for _, res in env_trace])
    errs = np.array([res.arrays.spacing_error_m[0, 1:] for _, res in env_trace])
    assert gaps.min() > 2.0 and np.sqrt(np.mean(errs**2)) < 1.5  # it keeps following on radar alone


def test_lqr_and_dmpc_default_reproduce_the_acc_fallback_actions_bit_for_bit():
    """tests/fixtures/degraded_acc_actions.npz: 120 steps behind NGSIM at 50 % Bernoulli loss (so the ACC
    fallback drives ~15 % of the follower-steps), made by the controllers before the kalman mode existed."""
    stored = np.load(Path(__file__).parent / "fixtures" / "degraded_acc_actions.npz")
    for algo in ("lqr-cacc", "dmpc-cacc"):
        trace = rollout(make_recipe(algo={"name": algo}, channel=_LOSSY), NGSIM, steps=120)
        adj = np.array([a[0] for _, _, a, _ in trace])
        assert (adj[:, 0, 1] == 0).any() and (adj[:, 0, 1] == 1).any()  # both modes drove
        np.testing.assert_array_equal(np.array([u[0] for _, u, *_ in trace]), stored[algo])
        np.testing.assert_array_equal(adj, stored[f"{algo}-adj"])
        assert make_recipe(algo={"name": algo}).algo.degraded == "acc"


def test_dmpc_kalman_mode_plans_on_the_estimate_as_the_predecessor_acceleration():
    r, obs = _fresh_obs({"name": "dmpc-cacc", "degraded": "kalman"})
    ctl = make_controller(r)
    ctl.reset(1, obs.n_vehicles)
    stale = replace(obs, age_ms=np.full_like(obs.age_ms, np.inf))
    ctl.act(stale)
    a_hat = ctl.estimator.x[..., kalman.ACCEL].copy()

    def command_with(estimate: np.ndarray) -> np.ndarray:
        ctl._accel_estimate = lambda _obs: estimate
        return ctl.act(stale)[0]

    # a predecessor estimated to pull away harder is followed with a higher command, follower by follower
    low, high = command_with(a_hat - 0.5), command_with(a_hat + 0.5)
    assert np.all(high > low + 1e-3)
