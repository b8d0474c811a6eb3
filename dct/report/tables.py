"""The report's tables: Tables II and III next to the paper's, every metric, wins and losses, and the
per-run appendix."""

from __future__ import annotations

from collections.abc import Sequence

from dct.analysis.compare import compare_data, format_cell, headline_view, method_size, size_label
from dct.methods import is_proposed, proposed_method
from dct.report.markdown import NOT_RUN, metric_table
from dct.report.paper import TABLE_II, TABLE_III, paper_table
from dct.report.rows import ReportInputs, Row

ALL_METRICS = ("string_stability", "comfort", "rms_spacing_error_m", "min_gap_m", "rms_jerk_mps3", "collisions")
_PAPER_METRICS = ("string_stability", "comfort")


def _n_cavs(inputs: ReportInputs) -> int:
    return max((len(r.metrics["cavs"]) for r in inputs.rows if r.metrics), default=5)


def pooled_sizes(rows: Sequence[Row]) -> dict[str, str]:
    """label -> `seeds × episodes` of each row's pooled (headline) episodes."""
    return {r.label: size_label(method_size([(run.info.get("seed"), headline_view(rm))
                                             for run, (_, rm) in zip(r.eval_runs, r.per_run, strict=True)]))
            for r in rows if r.per_run}  # fmt: skip


def _paper_comparison(inputs: ReportInputs, title: str, methods: Sequence[str], paper: Sequence[str],
                      name: str) -> list[str]:  # fmt: skip
    rows = [(r.label, r.metrics) for r in inputs.rows_of(methods)]
    sizes = pooled_sizes(inputs.rows_of(methods))
    return ([f"## {title}", ""] + metric_table(rows, _PAPER_METRICS, _n_cavs(inputs), sizes)
            + [f"The paper's {name} for reference:", ""] + paper_table(paper))  # fmt: skip


def tables_section(inputs: ReportInputs) -> list[str]:
    """Table II, Table III (each with the paper's), then every method and metric."""
    ours = proposed_method().label
    out = _paper_comparison(inputs, f"Table II: {ours} vs platoon control strategies (per CAV)", TABLE_II,
                            TABLE_II, "Table II")  # fmt: skip
    out += _paper_comparison(inputs, f"Table III: {ours} vs MARL baselines (per CAV)", TABLE_III,
                             TABLE_III, "Table III")  # fmt: skip
    every = [(r.label, r.metrics) for r in inputs.rows]
    return out + ["## Every method and metric", ""] + metric_table(every, ALL_METRICS, _n_cavs(inputs),
                                                                   pooled_sizes(inputs.rows))


def _overlap(m1, c1, m2, c2) -> bool:
    c1, c2 = c1 or 0.0, c2 or 0.0
    return abs(m1 - m2) <= c1 + c2


def wins_and_losses(rows: Sequence[Row]) -> list[str]:
    """Per metric and CAV: the best method, and where DCT-MARL stands with its 95 % CI."""
    present = [(r.label, r.metrics) for r in rows if r.metrics is not None]
    dct_rows = [r for r in rows if is_proposed(r.method) and r.metrics is not None]
    if not dct_rows or len(present) < 2:
        return ["DCT-MARL or every baseline is not run: no comparison.", ""]
    out = []
    data = compare_data(present, ("string_stability", "comfort", "collisions"))
    dct_k = next(k for k, (label, _) in enumerate(present) if label == dct_rows[0].label)
    for block in data["metrics"].values():
        wins, losses = [], []
        for i, cav in enumerate(data["cavs"]):
            best = block["best"][i]
            mine = block["rows"][dct_k]
            if mine["mean"][i] is None or not best:
                continue
            if dct_k in best:
                wins.append(cav)
                continue
            other = block["rows"][best[0]]
            overlap = _overlap(mine["mean"][i], mine["ci95"][i], other["mean"][i], other["ci95"][i])
            note = " (95 % CIs overlap)" if overlap else ""
            losses.append(f"{cav} to {other['run']}: {format_cell(other['mean'][i], None)} vs "
                          f"{format_cell(mine['mean'][i], None)}{note}")  # fmt: skip
        out.append(f"- {block['label']}: DCT-MARL best on {', '.join(wins) or 'no CAV'}"
                   + (f"; beaten on {'; '.join(losses)}" if losses else "") + ".")  # fmt: skip
    return out + [""]


def wins_section(inputs: ReportInputs) -> list[str]:
    return (["## Where DCT-MARL is best per CAV (pooled episodes, every method)", "",
             "The paper's style of comparison: seeds × episodes pooled, against every method; the fair "
             "comparison at the top judges by seed-level CIs against the tuned controllers.", ""]
            + wins_and_losses(inputs.rows))  # fmt: skip


def per_run(inputs: ReportInputs) -> list[tuple[str, dict]]:
    """(run label as `dct compare` prints it, run_metrics) of every eval run, row by row."""
    return [pr for r in inputs.rows for pr in r.per_run]


def appendix_section(inputs: ReportInputs) -> list[str]:
    runs = per_run(inputs)
    out = ["## Appendix: every eval run", "", "Each run's headline episodes, mean ± 95 % Student-t CI:", ""]
    sizes = {label: size_label(method_size([(0, headline_view(rm))])) for label, rm in runs}
    return out + (metric_table(runs, ALL_METRICS, sizes=sizes) if runs else [NOT_RUN, ""])
