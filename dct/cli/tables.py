"""Terminal tables shared by several commands (a run's per-CAV metrics)."""

from __future__ import annotations

from dct.analysis.compare import compare_table
from dct.cli.common import console
from dct.loaders import read_metrics as read_metrics  # the commands take it from here
from dct.loaders import run_label
from dct.registry import Run

TABLE_METRICS = (
    "string_stability", "comfort", "rms_spacing_error_m", "min_gap_m", "rms_jerk_mps3", "collisions",
)
SAFETY_METRIC = "safety_intervention_rate"


def table_metrics(metrics: list[dict]) -> tuple[str, ...]:
    """TABLE_METRICS, plus the safety layer's intervention rate when any of the runs had the layer on."""
    shielded = any(SAFETY_METRIC in m.get("metrics", {}) for m in metrics)
    return TABLE_METRICS + ((SAFETY_METRIC,) if shielded else ())


def metrics_table(run: Run, metrics: dict):
    n = metrics.get("episodes", 0)
    return compare_table(
        [(run_label(run), metrics)], table_metrics([metrics]), title=f"{run.id}: {n} episode(s), mean ± 95 % CI",
        width=console.width,
    )
