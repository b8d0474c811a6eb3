"""Seed-level statistics (Agarwal et al. 2021): mean, IQM and probability of improvement with stratified bootstrap CIs.

A score matrix is (runs, tasks): a run is the unit that is resampled (a training seed; an episode when a
method has a single seed) and a task is a stratum that is never mixed (an eval leader profile). NaN marks
a missing entry; each task resamples only its own finite entries.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

CONFIDENCE = 0.95
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its percentile bootstrap interval (lo == hi == value when nothing varies)."""

    value: float
    lo: float
    hi: float

    def separated(self, other: Estimate, lower_is_better: bool) -> bool:
        """True when this whole interval lies strictly on the better side of the other's."""
        return self.hi < other.lo if lower_is_better else self.lo > other.hi


def _columns(scores: np.ndarray) -> list[np.ndarray]:
    """Each task's finite entries."""
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"a score matrix is (runs, tasks), got shape {x.shape}")
    return [col[np.isfinite(col)] for col in x.T]


def _flat(columns: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(columns) if columns else np.empty(0)


def mean_rows(values: np.ndarray) -> np.ndarray:
    """Mean of each row of a (reps, n) array."""
    return values.mean(axis=-1)


def iqm_rows(values: np.ndarray) -> np.ndarray:
    """Interquartile mean of each row: floor(n/4) values cut at each end (scipy's trim_mean(x, 0.25))."""
    n = values.shape[-1]
    cut = int(0.25 * n)
    return np.sort(values, axis=-1)[..., cut : n - cut].mean(axis=-1)


def aggregate_mean(scores: np.ndarray) -> float:
    """Mean of every finite entry (for a full matrix: the mean over seeds of each seed's mean)."""
    flat = _flat(_columns(scores))
    return float(mean_rows(flat)) if flat.size else math.nan


def aggregate_iqm(scores: np.ndarray) -> float:
    """Interquartile mean of every finite entry."""
    flat = _flat(_columns(scores))
    return float(iqm_rows(flat)) if flat.size else math.nan


def _resample(columns: list[np.ndarray], reps: int, rng: np.random.Generator) -> np.ndarray:
    """(reps, n) draws: each task's entries resampled with replacement within the task."""
    parts = [col[rng.integers(0, col.size, size=(reps, col.size))] for col in columns if col.size]
    return np.concatenate(parts, axis=1) if parts else np.empty((reps, 0))


def _interval(draws: np.ndarray, confidence: float) -> tuple[float, float]:
    tail = 50.0 * (1.0 - confidence)
    lo, hi = np.percentile(draws, [tail, 100.0 - tail])
    return float(lo), float(hi)


def bootstrap_aggregate(
    scores: np.ndarray,
    statistic: Callable[[np.ndarray], np.ndarray] = mean_rows,
    reps: int = BOOTSTRAP_REPS,
    seed: int = BOOTSTRAP_SEED,
    confidence: float = CONFIDENCE,
) -> Estimate:
    """`statistic` (mean_rows or iqm_rows) of the matrix with a stratified percentile bootstrap interval."""
    columns = _columns(scores)
    flat = _flat(columns)
    if not flat.size:
        return Estimate(math.nan, math.nan, math.nan)
    value = float(statistic(flat))
    draws = statistic(_resample(columns, reps, np.random.default_rng(seed)))
    lo, hi = _interval(draws, confidence)
    return Estimate(value, lo, hi)


def _task_improvement(x: np.ndarray, y: np.ndarray, lower_is_better: bool) -> np.ndarray:
    """P(X improves on Y) for one task: share of (x, y) pairs where x is better, ties counting half
    (the Mann-Whitney U statistic over m·n). x (..., m), y (..., n) -> (...)."""
    diff = x[..., :, None] - y[..., None, :]
    better = diff < 0 if lower_is_better else diff > 0
    return (better + 0.5 * (diff == 0)).mean(axis=(-2, -1))


def probability_of_improvement(x_scores: np.ndarray, y_scores: np.ndarray, lower_is_better: bool) -> float:
    """Average over tasks of P(X better than Y): X's run beats Y's run on that task (ties count half).

    `lower_is_better` gives the direction (S_i: True, so X improves where its S_i is smaller). Tasks where
    either method has no finite entry are skipped.
    """
    probs = [
        float(_task_improvement(cx, cy, lower_is_better))
        for cx, cy in zip(_columns(x_scores), _columns(y_scores), strict=True)
        if cx.size and cy.size
    ]
    return float(np.mean(probs)) if probs else math.nan


def bootstrap_improvement(
    x_scores: np.ndarray,
    y_scores: np.ndarray,
    lower_is_better: bool,
    reps: int = BOOTSTRAP_REPS,
    seed: int = BOOTSTRAP_SEED,
    confidence: float = CONFIDENCE,
) -> Estimate:
    """probability_of_improvement with an interval from resampling X and Y independently within each task."""
    rng = np.random.default_rng(seed)
    value = probability_of_improvement(x_scores, y_scores, lower_is_better)
    if math.isnan(value):
        return Estimate(math.nan, math.nan, math.nan)
    per_task = []
    for cx, cy in zip(_columns(x_scores), _columns(y_scores), strict=True):
        if not (cx.size and cy.size):
            continue
        rx = cx[rng.integers(0, cx.size, size=(reps, cx.size))]
        ry = cy[rng.integers(0, cy.size, size=(reps, cy.size))]
        per_task.append(_task_improvement(rx, ry, lower_is_better))
    lo, hi = _interval(np.mean(per_task, axis=0), confidence)
    return Estimate(value, lo, hi)


def score_matrix(
    rows: list[dict[str, list[float]]], tasks: list[str] | None = None
) -> tuple[np.ndarray, list[str]]:
    """(runs, tasks) matrix from one {task: [values]} dict per run: each entry is the mean of that run's
    finite values on the task (NaN if none). Tasks default to the union, in first-seen order."""
    if tasks is None:
        tasks = list(dict.fromkeys(t for row in rows for t in row))
    out = np.full((len(rows), len(tasks)), np.nan)
    for r, row in enumerate(rows):
        for t, task in enumerate(tasks):
            values = np.asarray([v for v in row.get(task, []) if v is not None], dtype=np.float64)
            values = values[np.isfinite(values)]
            if values.size:
                out[r, t] = values.mean()
    return out, tasks


def episode_matrix(values_by_task: dict[str, list[float]], tasks: list[str] | None = None) -> np.ndarray:
    """(episodes, tasks) matrix of one seed's episodes, padded with NaN: the resampling unit when a method
    has one seed (the interval then says how much the episodes vary, not the seeds)."""
    tasks = list(values_by_task) if tasks is None else tasks
    clean = {t: [v for v in values_by_task.get(t, []) if v is not None and math.isfinite(v)] for t in tasks}
    depth = max((len(v) for v in clean.values()), default=0)
    out = np.full((depth, len(tasks)), np.nan)
    for t, task in enumerate(tasks):
        out[: len(clean[task]), t] = clean[task]
    return out
