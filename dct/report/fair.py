"""The report's lead: one fair table (tuned classical controllers vs every learner, training profiles vs
test split, and the stress suite when it ran) and where DCT-MARL wins, ties and loses, from the data."""

from __future__ import annotations

from collections.abc import Sequence

from dct.analysis.summary import (
    SPLIT_LABELS,
    STRESS,
    scalar_heading,
    split_methods,
    summary_caption,
    summary_data,
    summary_lines,
    verdict_lines,
)
from dct.core.recipe import LEARNING_ALGOS
from dct.methods import BOUND, is_proposed
from dct.report.markdown import md_table
from dct.report.rows import ReportInputs, Row
from dct.report.seed_stats import row_methods
from dct.report.stress import stress_results, stress_view

TUNED = "tuned"
OPPONENT_KIND = "tuned classical controller"


def fair_rows(rows: Sequence[Row]) -> tuple[list[Row], list[Row]]:
    """(tuned classical rows, learner rows) with finished eval runs, in table order."""
    ran = [r for r in rows if r.eval_runs]
    return ([r for r in ran if r.variant == TUNED and r.method not in LEARNING_ALGOS],
            [r for r in ran if r.method in LEARNING_ALGOS])  # fmt: skip


def bound_rows(rows: Sequence[Row]) -> list[Row]:
    """The preview bound's rows with finished eval runs (the reference of the gap column)."""
    return [r for r in rows if r.eval_runs and r.method == BOUND]


def rows_summary(inputs: ReportInputs, rows: Sequence[Row]) -> dict:
    """summary_data of these rows: training profiles, test split and, when the report ran it, the stress
    suite (safety layer on, every condition; one seed's policy, so its CIs are over episodes). Where the
    preview bound has a finished cell it leads the table as the reference, and every row gets its gap to it."""
    bounds = bound_rows(inputs.rows)
    rows = [*bounds[:1], *(r for r in rows if not bounds or r is not bounds[0])]
    per_split = split_methods(row_methods(rows))
    stress = stress_results(inputs)
    if stress:
        per_split[STRESS] = [(r.label, [(0, view)]) for r in rows if (view := stress_view(stress.get(r.key, [])))]
    return summary_data(per_split, bound=bounds[0].label if bounds else None)


def summary_md(data: dict) -> list[str]:
    """The Markdown table of summary_data (a method's splits on adjacent rows), then its caption."""
    lines = [[m, split, size, *(f"**{t}**" if bold else t for t, bold in cells)]
             for m, split, size, cells in summary_lines(data)]  # fmt: skip
    header = ["Method", "Split", "seeds × ep.", *(scalar_heading(meta) for meta in data["scalars"])]
    return md_table(header, lines) + [summary_caption(data), ""]


def subject_labels(rows: Sequence[Row]) -> list[str]:
    """DCT-MARL's rows: the method as each sweep's recipe has it (no variant, no other axis value); several
    where the report holds several sweeps of DCT-MARL (e.g. the paper's learner and dct's)."""
    return [r.label for r in rows if is_proposed(r.method) and r.plain and r.variant is None]


def fair_section(inputs: ReportInputs) -> list[str]:
    """The fair table and the verdict sentences, then the same table over every method (defaults too)."""
    tuned, learners = fair_rows(inputs.rows)
    out = ["## The fair comparison: tuned classical controllers vs every learner", ""]
    everyone = [r for r in inputs.rows if r.eval_runs]
    if not tuned and not learners:
        out += ["No tuned classical controller or learner has a finished evaluation.", ""]
        return out + (["### Every method", ""] + summary_md(rows_summary(inputs, everyone)) if everyone else [])
    data = rows_summary(inputs, [*tuned, *learners])
    inputs.fair = data
    names = [SPLIT_LABELS.get(s, s) for s in data["splits"] if any(r["split"] == s for r in data["rows"])]
    splits = " and ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else names)
    out += [f"Every learner and every tuned classical controller (the gains of `dct tune`, "
            f"recipes/paper/tuned/) on the {splits}, in one setting.", ""]  # fmt: skip
    subjects = subject_labels(learners) if tuned else []
    verdicts = {s: verdict_lines(data, s, [r.label for r in tuned], OPPONENT_KIND) for s in subjects}
    if not tuned:
        out += ["No tuned classical controller ran (`dct sweep recipes/sweeps/classical.yaml`): no verdict.", ""]
    elif not subjects:
        out += ["DCT-MARL has no finished evaluation: no verdict.", ""]
    for lines in verdicts.values():
        head = lines[: lines.index("")] if "" in lines else lines
        out += [" ".join(head), ""]
    out += summary_md(data)
    for subject, lines in verdicts.items():
        bullets = [line for line in lines if line.startswith("- ")]
        who = "DCT-MARL" if len(verdicts) == 1 else subject
        out += [f"Where {who} wins, ties and loses against the best tuned classical controller of each metric "
                "and split:", "", *bullets, ""]  # fmt: skip
    if len(everyone) > len(tuned) + len(learners):
        out += ["### Every method, default gains too", ""] + summary_md(rows_summary(inputs, everyone))
    return out
