"""Terminal tables shared by several commands (a run's per-CAV metrics)."""

from __future__ import annotations

from dct.analysis.compare import compare_table
from dct.analysis.loaders import read_metrics as read_metrics  # the commands take it from here
from dct.analysis.loaders import run_label
from dct.cli.common import console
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


def headline_table(metrics: dict):
    """Per split: episodes, the all-CAV mean S_i (the headline) and the CAV2-5 mean (secondary)."""
    from rich.table import Table

    from dct.analysis.bound import TEST, TRAIN, mean_s, split_metrics

    table = Table(title="headline: mean S_i over all CAVs (CAV2–5: secondary, it can hide a sacrificed CAV1)")
    for col in ("split", "episodes", "S_i all CAVs", "S_i CAV2–5 (secondary)"):
        table.add_column(col, justify="left" if col == "split" else "right")
    splits = metrics.get("splits") or {}
    for split in (TRAIN, TEST):
        if split_metrics(metrics, split) is None:
            continue
        n = (splits.get(split) or {}).get("episodes", metrics.get("episodes") if split == TRAIN else None)
        s_all, s_rest = mean_s(metrics, split), mean_s(metrics, split, first_cav=2)
        table.add_row(split, str(n if n is not None else "—"), "—" if s_all is None else f"{s_all:.4f}",
                      "—" if s_rest is None else f"{s_rest:.4f}")  # fmt: skip
    return table
