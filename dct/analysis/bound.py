"""The headline figures of a run's metrics.json: all-CAV mean S_i per split, and the gap to the preview bound.

The headline is the mean over every CAV (CAV1..CAV(N-1)): a mean over CAV2 onwards can be lowered by
sacrificing CAV1, so it is a secondary figure, labelled as such wherever it is shown.
"""

from __future__ import annotations

import math

TRAIN, TEST = "train", "test"


def split_metrics(metrics: dict, split: str) -> dict | None:
    """The metric aggregates of one split of a metrics.json (train: the recipe's eval profiles)."""
    splits = metrics.get("splits") or {}
    if split in splits and isinstance(splits[split], dict):
        return splits[split].get("metrics")
    return metrics.get("metrics") if split == TRAIN else None


def mean_s(metrics: dict, split: str, first_cav: int = 1) -> float | None:
    """Mean S_i over CAV first_cav.. of one split (first_cav 1: the all-CAV headline; 2: CAV2 onwards)."""
    agg = split_metrics(metrics, split)
    means = ((agg or {}).get("string_stability") or {}).get("mean") or []
    values = [v for v in means[first_cav - 1 :] if v is not None and math.isfinite(v)]
    if not values or len(values) != len(means[first_cav - 1 :]):
        return None
    return sum(values) / len(values)


def worst_cav(metrics: dict, split: str, name: str) -> float | None:
    """The largest per-CAV mean of metric `name` (e.g. rms_jerk_mps3) in one split."""
    agg = split_metrics(metrics, split)
    means = [v for v in ((agg or {}).get(name) or {}).get("mean") or [] if v is not None]
    return max(means) if means else None


def gap_to_bound(s: float | None, bound: float | None) -> float | None:
    """(S - S_preview) / S_preview: 0 at the bound, 0.10 = 10 % above it; None where either is missing."""
    if s is None or bound is None or bound <= 0:
        return None
    return (s - bound) / bound
