"""Seed-level statistics: point estimates equal rliable's, intervals agree with its stratified bootstrap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dct.analysis import stats as st

# rliable hands arch a RandomState, which arch deprecates; the warning is theirs, not ours
pytestmark = pytest.mark.filterwarnings("ignore:random_state is deprecated:FutureWarning")


def _matrix(seed: int, runs: int = 5, tasks: int = 6, ties: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.lognormal(mean=-2.0, sigma=1.0, size=(runs, tasks))  # S_i-like: positive, heavy tail
    return np.round(x, 1) if ties else x


@pytest.mark.parametrize("seed", range(5))
def test_point_estimates_equal_rliable(seed):
    from rliable import metrics as rlm

    x = _matrix(seed, runs=3 + seed, tasks=2 + seed)
    assert st.aggregate_mean(x) == pytest.approx(float(rlm.aggregate_mean(x)), rel=1e-12)
    assert st.aggregate_iqm(x) == pytest.approx(float(rlm.aggregate_iqm(x)), rel=1e-12)


@pytest.mark.parametrize("ties", [False, True])
def test_probability_of_improvement_equals_rliable_in_both_directions(ties):
    from rliable import metrics as rlm

    x, y = _matrix(1, 3, 6, ties), _matrix(2, 4, 6, ties)
    # rliable: higher is better. For S_i (lower is better) X improves where -X beats -Y.
    assert st.probability_of_improvement(x, y, lower_is_better=False) == pytest.approx(
        float(rlm.probability_of_improvement(x, y)), abs=1e-12
    )
    assert st.probability_of_improvement(x, y, lower_is_better=True) == pytest.approx(
        float(rlm.probability_of_improvement(-x, -y)), abs=1e-12
    )
    # the two directions are complementary
    up = st.probability_of_improvement(x, y, lower_is_better=True)
    assert up + st.probability_of_improvement(y, x, lower_is_better=True) == pytest.approx(1.0)


def test_probability_of_improvement_direction_by_hand():

    good = np.array([[0.1, 0.2], [0.15, 0.25]])  # lower S_i on every task
    bad = np.array([[0.3, 0.4], [0.35, 0.5], [0.32, 0.45]])
    assert st.probability_of_improvement(good, bad, lower_is_better=True) == 1.0
    assert st.probability_of_improvement(bad, good, lower_is_better=True) == 0.0
    # one task with an exact tie: half credit there
    assert st.probability_of_improvement(np.array([[1.0, 2.0]]), np.array([[1.0, 3.0]]), True) == 0.75


def test_iqm_by_hand():

    x = np.arange(1.0, 9.0).reshape(4, 2)  # 8 entries: cut 2 each end -> mean(3, 4, 5, 6)
    assert st.aggregate_iqm(x) == 4.5
    assert st.aggregate_iqm(np.array([[1.0], [2.0], [100.0]])) == pytest.approx(103 / 3)  # n=3 cuts none


@pytest.mark.slow  # seconds: kept out of the fast subset
def test_bootstrap_intervals_agree_with_rliable():
    from rliable import library as rly  # imported here: 2 s that the fast subset's collection skips
    from rliable import metrics as rlm

    x = _matrix(3, runs=5, tasks=6)
    # rliable's reference at 5,000 reps (a Python call per rep: 7 s per statistic; 25 s at 20,000): its
    # interval ends then sit within 2.2 % of the width of ours at 20,000, inside the 5 % tolerance
    _, rl_mean = rly.get_interval_estimates(
        {"x": x},
        lambda s: np.array([rlm.aggregate_mean(s)]),
        reps=5000,
        random_state=np.random.RandomState(0),
    )
    _, rl_iqm = rly.get_interval_estimates(
        {"x": x},
        lambda s: np.array([rlm.aggregate_iqm(s)]),
        reps=5000,
        random_state=np.random.RandomState(0),
    )
    for mine, theirs in ((st.bootstrap_aggregate(x, st.mean_rows, 20000, 0), rl_mean["x"]),
                         (st.bootstrap_aggregate(x, st.iqm_rows, 20000, 0), rl_iqm["x"])):  # fmt: skip
        width = float(theirs[1, 0] - theirs[0, 0])
        assert width > 0
        assert mine.lo == pytest.approx(float(theirs[0, 0]), abs=0.05 * width)
        assert mine.hi == pytest.approx(float(theirs[1, 0]), abs=0.05 * width)
        assert mine.lo < mine.value < mine.hi


@pytest.mark.slow  # seconds: kept out of the fast subset
def test_improvement_interval_agrees_with_rliable():
    from rliable import library as rly  # imported here: 2 s that the fast subset's collection skips
    from rliable import metrics as rlm

    x, y = _matrix(4, 3, 6) * 0.8, _matrix(5, 3, 6)
    # rliable's reference at 1,000 reps: its Mann-Whitney per task and rep is a minute of CPU at 5,000; the
    # intervals move in steps of 1/54 here (3 x 3 runs x 6 tasks), and one step is inside the tolerance
    _, rl = rly.get_interval_estimates(
        {"xy": [-x, -y]}, rlm.probability_of_improvement, reps=1000, random_state=np.random.RandomState(0)
    )
    mine = st.bootstrap_improvement(x, y, lower_is_better=True, reps=5000, seed=0)
    lo, hi = np.ravel(rl["xy"])
    assert hi - lo > 0
    assert mine.lo == pytest.approx(float(lo), abs=0.08 * (hi - lo))
    assert mine.hi == pytest.approx(float(hi), abs=0.08 * (hi - lo))


def test_bootstrap_is_seeded():

    x = _matrix(6)
    a = st.bootstrap_aggregate(x, st.mean_rows, 500, seed=7)
    assert a == st.bootstrap_aggregate(x, st.mean_rows, 500, seed=7)
    assert a != st.bootstrap_aggregate(x, st.mean_rows, 500, seed=8)


def test_stratified_resampling_never_mixes_tasks():

    # task 0 is always 0, task 1 always 1: every stratified draw has mean 0.5 exactly
    x = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    est = st.bootstrap_aggregate(x, st.mean_rows, 200, 0)
    assert est.value == est.lo == est.hi == 0.5


def test_nan_entries_are_left_out_of_their_task():

    x = np.array([[1.0, 10.0], [3.0, np.nan], [np.nan, np.nan]])
    assert st.aggregate_mean(x) == pytest.approx(14 / 3)
    est = st.bootstrap_aggregate(x, st.mean_rows, 300, 0)
    assert math.isfinite(est.lo) and est.lo >= 11 / 3 - 1e-12 and est.hi <= 17 / 3 + 1e-12
    assert math.isnan(st.aggregate_mean(np.full((2, 2), np.nan)))


def test_score_matrix_is_per_run_means_per_task():

    rows = [{"a": [1.0, 3.0], "b": [10.0]}, {"a": [5.0, None], "c": [7.0]}]
    m, tasks = st.score_matrix(rows)
    assert tasks == ["a", "b", "c"]
    np.testing.assert_array_equal(m, [[2.0, 10.0, np.nan], [5.0, np.nan, 7.0]])
    e = st.episode_matrix({"a": [1.0, 2.0, None], "b": [4.0]})
    np.testing.assert_array_equal(e, [[1.0, 4.0], [2.0, np.nan]])
