"""The report's seed-level table: per seed first, then across seeds, with bootstrap CIs and P(improvement)."""

from __future__ import annotations

from collections.abc import Sequence

from dct.analysis.compare import (
    format_interval,
    headline_view,
    improvement_data,
    seed_compare_data,
    size_label,
    split_view,
    view_methods,
)
from dct.data.splits import TEST_SPLIT
from dct.report.markdown import md_table
from dct.report.rows import ReportInputs, Row

SEED_METRICS = ("string_stability", "comfort", "rms_jerk_mps3", "min_gap_m", "collisions")


def row_methods(rows: Sequence[Row]) -> list[tuple[str, list[tuple[object, dict]]]]:
    """seed_compare_data's input: each row with eval runs, its runs as (root seed, run_metrics), every
    split (view_methods narrows them)."""
    return [(row.label, [(run.info.get("seed"), rm) for run, (_, rm) in zip(row.eval_runs, row.per_run, strict=True)])
            for row in rows if row.eval_runs]  # fmt: skip


def seed_table(data: dict) -> list[str]:
    """Markdown of seed_compare_data: `value [95 % CI]` per CAV, seeds × episodes, bold where CIs separate."""
    lines = []
    stat = data["stat"]
    for block in data["metrics"].values():
        arrow = "↓" if block["lower_is_better"] else "↑"
        unit = f" [{block['unit']}]" if block["unit"] else ""
        for k, row in enumerate(block["rows"]):
            cells = [f"**{format_interval(est)}**" if k in block["best"][i] else format_interval(est)
                     for i, est in enumerate(row[stat])]  # fmt: skip
            head = f"{block['label']}{unit} {arrow}" if k == 0 else ""
            lines.append([head, row["method"], size_label(data["methods"][k]), *cells])
    return md_table(["Metric", "Method", "seeds × ep.", *data["cavs"]], lines)


def improvement_lines(data: dict, subject: str) -> list[str]:
    """P(subject improves on each other method) [95 % CI], one bullet per method."""
    if subject not in data["methods"]:
        return []
    a = data["methods"].index(subject)
    out = []
    for b, other in enumerate(data["methods"]):
        est, unit = data["matrix"][a][b], data["units"][a][b]
        if b == a:
            continue
        over = " (over episodes: a single seed on one side)" if unit == "episodes" else ""
        out.append(f"- P({subject} improves on {other}) = {format_interval(est)}{over}")
    return out + [""]


def seed_section(inputs: ReportInputs) -> list[str]:
    """Every method's seed-level numbers per CAV, the training profiles and then the test split, and
    P(DCT-MARL improves on X) on S_i."""
    grouped = row_methods(inputs.rows)
    methods = view_methods(grouped, headline_view)
    out = ["## Seed-level statistics per CAV", ""]
    if not methods:
        return out + ["No eval run finished: nothing to compare.", ""]
    out += ["Each seed is first reduced to its mean over episodes (per eval profile); the cells are the mean "
            "over seeds with a 95 % stratified bootstrap CI (seeds resampled within each profile, seeded). "
            "Bold only where one method's CI lies clear of every other's. A method with one seed resamples "
            "its episodes (`ep.`), which says nothing about seed-to-seed variance.", ""]  # fmt: skip
    out += ["### Training profiles (the paper's evaluation)", ""] + seed_table(seed_compare_data(methods, SEED_METRICS))
    test = view_methods(grouped, lambda rm: split_view(rm, TEST_SPLIT))
    if test:
        out += ["### Test split (leaders no recipe trains on)", ""] + seed_table(seed_compare_data(test, SEED_METRICS))
    dct = next((label for label, _ in methods if label.startswith("DCT-MARL")), None)
    if dct is not None and len(methods) > 1:
        out += ["Probability of improvement on string stability S_i, training profiles (every profile × CAV a "
                "task):", ""]  # fmt: skip
        out += improvement_lines(improvement_data(methods, "string_stability"), dct)
    return out
