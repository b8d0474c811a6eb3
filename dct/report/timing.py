"""The report's decision-time section: act() wall time measured in every eval cell, next to the paper's."""

from __future__ import annotations

from collections.abc import Sequence

from dct.core.safeload import load_json
from dct.methods import is_proposed
from dct.registry import Run
from dct.report.markdown import NOT_RUN, md_table
from dct.report.paper import PAPER_DECISION_MS
from dct.report.rows import ReportInputs, Row


def _timing(run: Run) -> dict | None:
    try:
        return load_json((run.dir / "timing.json").read_bytes(), "timing.json", ValueError)
    except (OSError, ValueError):
        return None


def _timing_line(row: Row) -> list[str]:
    timings = [t for run in row.eval_runs if (t := _timing(run)) and t.get("act_calls")]
    if not timings:
        return [row.label, NOT_RUN, "", "", "", ""]
    calls = sum(t["act_calls"] for t in timings)
    per_platoon = sum(t["act_per_platoon_step_ms"] * t["act_calls"] for t in timings) / calls
    per_call = sum(t["act_mean_ms"] * t["act_calls"] for t in timings) / calls
    p95 = max(t["act_p95_ms"] for t in timings)
    wall = sum(t["eval_wall_s"] for t in timings) * 1e3 / sum(t["platoon_steps"] for t in timings)
    jobs = max(t.get("parallel_jobs", 1) for t in timings)
    return [row.label, f"{per_platoon:.3f}", f"{per_call:.3f} (p95 {p95:.3f})", f"{wall:.3f}",
            f"{PAPER_DECISION_MS:g}" if is_proposed(row.method) else "", str(jobs)]  # fmt: skip


def decision_time_lines(rows: Sequence[Row]) -> list[str]:
    return md_table(
        ["Method", "act() per platoon-step [ms]", "act() per call, E platoons [ms]",
         "whole eval per platoon-step [ms]", "paper [ms]", "cells in parallel"], [_timing_line(r) for r in rows],
    )  # fmt: skip


def decision_section(inputs: ReportInputs) -> list[str]:
    out = ["## Decision time per step", ""]
    out += ["Wall time of the controller's act() measured in every eval cell (timing.json of the eval run), "
            f"next to the paper's ≈ {PAPER_DECISION_MS:g} ms per decision step (3.7 s per 600-step simulation "
            "on a 2.0 GHz quad-core i5). act() decides E platoons at once; the per-platoon figure divides by E. "
            "Cells ran in parallel, so the figures include contention for the cores.", ""]  # fmt: skip
    return out + decision_time_lines(inputs.rows)
