"""Metrics of DESIGN section 6 on small hand-computed traces, one term at a time."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dct.analysis import metrics as M
from dct.analysis.episodes import EpisodeTrace

NAN = np.nan


def col(*cavs):
    """(T, N) array with a NaN leader column and the given CAV columns."""
    a = np.array(cavs, dtype=float).T
    return np.hstack([np.full((a.shape[0], 1), NAN), a])


def make_trace(T=4, N=3, **fields) -> EpisodeTrace:
    base = {
        "step": np.arange(T),
        "t_s": 0.1 * np.arange(1, T + 1),
        "position_m": np.zeros((T, N)),
        "speed_mps": np.full((T, N), 10.0),
        "accel_mps2": np.zeros((T, N)),
        "command_mps2": np.zeros((T, N)),
        "gap_m": col(*[[5.0] * T] * (N - 1)),
        "spacing_error_m": col(*[[0.0] * T] * (N - 1)),
        "speed_error_mps": col(*[[0.0] * T] * (N - 1)),
        "reward": col(*[[0.0] * T] * (N - 1)),
        "collided": np.zeros(T, bool),
        "delay_ms": np.zeros((T, N, N)),
        "dropped": np.zeros((T, N, N), bool),
        "adjacency": np.zeros((T, N, N), np.int8),
        "adjacency_logged": np.ones(T, bool),
    }
    base.update(fields)
    return EpisodeTrace(env=0, episode=0, profile=None, seed=None, **base)


# e: CAV1 [1, -1, 2], CAV2 [0, 2, 0]; v: leader 10, CAV1 [9, 10, 11], CAV2 [10, 10, 12]
E3 = col([1, -1, 2], [0, 2, 0])
V3 = np.array([[10, 9, 10], [10, 10, 10], [10, 11, 12]], dtype=float)


def test_string_stability_uses_predecessor_speed_difference():
    # CAV1: dv = [1, 0, -1] -> (2 + 1 + 5)/3; CAV2: dv = v1 - v2 = [-1, 0, -1] -> (1 + 4 + 1)/3.
    # (Using the leader's speed for CAV2 would give 8/3, not 2.)
    np.testing.assert_allclose(M.string_stability(E3, V3), [8 / 3, 2.0])


def test_string_stability_weight_matrix():
    np.testing.assert_allclose(M.string_stability(E3, V3, np.diag([2.0, 0.5]))[0], 13 / 3)
    # off-diagonal terms add 2 * 0.5 * e * dv: CAV1 (3 + 1 + 3)/3
    np.testing.assert_allclose(M.string_stability(E3, V3, [[1, 0.5], [0.5, 1]])[0], 7 / 3)


def test_comfort_averages_over_t_minus_one_changes():
    acc = np.zeros((4, 3))
    acc[:, 1] = [0.0, 0.15, 0.15, 0.0]  # changes 0.15, 0, -0.15 -> (0.25 + 0 + 0.25)/3
    acc[:, 2] = [0.0, 0.3, 0.3, 0.3]  # one full-scale change -> 1 - 1/3
    np.testing.assert_allclose(M.comfort(acc), [5 / 6, 2 / 3])  # dividing by T=4 would give 0.875
    np.testing.assert_allclose(M.comfort(acc, a_norm_mps2=0.15), [1 - 2 / 3, 1 - 4 / 3])


def test_spacing_error_rms_and_max():
    np.testing.assert_allclose(M.rms_spacing_error(E3), [math.sqrt(2.0), math.sqrt(4 / 3)])
    np.testing.assert_allclose(M.max_abs_spacing_error(col([1, -3, 2], [0, 0.5, 0])), [3.0, 0.5])


def test_min_gap():
    np.testing.assert_allclose(M.min_gap(col([10, 8, 9], [4, 6, 3.5])), [8.0, 3.5])


def test_min_time_to_collision_only_counts_closing_steps():
    gap = col([10, 8, 6], [5, 5, 5])
    v = np.array([[10, 12, 9], [10, 10, 8], [10, 14, 13]], dtype=float)
    # CAV1 closing speeds [2, 0, 4] -> TTC [5, -, 1.5]; CAV2 v2 - v1 = [-3, -2, -1] never closes
    ttc = M.min_time_to_collision(gap, v)
    assert ttc[0] == pytest.approx(1.5)
    assert ttc[1] == math.inf


def test_collisions_count_onsets():
    gap = col([1, 0, -1, 2, 0], [3, 3, 3, 3, 3])
    np.testing.assert_array_equal(M.collisions(gap), [2, 0])


def test_rms_jerk_divides_by_dt():
    acc = np.zeros((3, 2))
    acc[:, 1] = [0.0, 0.1, 0.3]  # jerk [1, 2] m/s^3
    np.testing.assert_allclose(M.rms_jerk(acc, 0.1), [math.sqrt(2.5)])
    np.testing.assert_allclose(M.rms_jerk(acc, 0.2), [math.sqrt(2.5) / 2])


def test_l2_string_gain_along_platoon():
    e = col([3, 4], [0, 10], [0, 0])  # norms 5, 10, 0
    gain = M.l2_string_gain(e)
    assert math.isnan(gain[0])  # CAV1 has no follower-error predecessor
    np.testing.assert_allclose(gain[1:], [2.0, 0.0])
    assert math.isnan(M.l2_string_gain(col([0, 0], [1, 1]))[1])  # 0 in the denominator


def test_episode_return_sums_rewards_per_agent():
    np.testing.assert_allclose(M.episode_return(col([-1, -2, -0.5], [0, -1, 0])), [-3.5, -1.0])


def test_episode_metrics_per_cav_and_json():
    acc = np.zeros((4, 3))
    acc[:, 1] = [0.0, 0.15, 0.15, 0.0]
    tr = make_trace(accel_mps2=acc, reward=col([-1, -1, -1, -1], [0, 0, 0, -2]))
    out = M.episode_metrics(tr)  # dt inferred from t_s = 0.1 s
    # the safety layer's metrics need its log field: a run without the layer keeps its old metrics exactly
    assert list(out) == [name for name, m in M.METRICS.items() if m.requires is None]
    assert all(len(v) == 2 for v in out.values())
    assert out["comfort"] == pytest.approx([5 / 6, 1.0])
    assert out["rms_jerk_mps3"][0] == pytest.approx(math.sqrt((1.5**2 * 2) / 3))
    assert out["episode_return"] == pytest.approx([-4.0, -2.0])
    assert out["min_ttc_s"] == [None, None]  # nobody closes in: inf is reported as None
    assert out["l2_gain"][0] is None
    json.dumps(out, allow_nan=False)


def test_t_critical_values():
    assert M.t_critical_95(1) == pytest.approx(12.706, abs=1e-3)
    assert M.t_critical_95(9) == pytest.approx(2.262, abs=1e-3)
    assert M.t_critical_95(40) == pytest.approx(2.0211, abs=1e-3)
    assert M.t_critical_95(10_000) == pytest.approx(1.96, abs=1e-3)


def test_mean_ci95_t_distribution():
    mean, half, n = M.mean_ci95([1.0, 2.0, 3.0, None])
    assert (mean, n) == (2.0, 3)
    assert half == pytest.approx(4.3027 * 1.0 / math.sqrt(3))  # t_{0.975,2} * sd / sqrt(n)
    assert M.mean_ci95([4.0]) == (4.0, None, 1)
    assert M.mean_ci95([None]) == (None, None, 0)


def test_run_metrics_aggregates_over_episodes():
    traces = []
    for k in (1.0, 2.0, 3.0):  # CAV1 constant spacing error k -> S_1 = k^2
        traces.append(make_trace(spacing_error_m=col([k] * 4, [0.0] * 4)))
    rm = M.run_metrics(traces, dt_s=0.1)
    assert rm["episodes"] == 3 and rm["cavs"] == ["CAV1", "CAV2"]
    s = rm["metrics"]["string_stability"]
    assert s["mean"] == pytest.approx([14 / 3, 0.0])
    sd = float(np.std([1.0, 4.0, 9.0], ddof=1))
    assert s["ci95"][0] == pytest.approx(4.3027 * sd / math.sqrt(3))
    assert s["n"] == [3, 3]
    assert rm["metrics"]["min_ttc_s"]["n"] == [0, 0]
    json.dumps(rm, allow_nan=False)


def test_metric_registry_directions():
    assert M.METRICS["string_stability"].lower_is_better
    assert not M.METRICS["comfort"].lower_is_better
    assert not M.METRICS["min_gap_m"].lower_is_better
    assert M.METRICS["rms_jerk_mps3"].unit == "m/s³"


def test_safety_metrics_appear_with_the_layers_log_field():
    tr = make_trace(safety_delta_mps2=col([0.0, -1.0, 0.0, -0.5], [0.0, 0.0, 0.0, 0.0]))
    out = M.episode_metrics(tr)
    assert list(out) == list(M.METRICS)
    assert out["safety_intervention_rate"] == pytest.approx([0.5, 0.0])
    assert out["safety_mean_delta_mps2"][0] == pytest.approx(-0.75) and out["safety_mean_delta_mps2"][1] is None
