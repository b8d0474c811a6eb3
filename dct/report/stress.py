"""The report's stress table: every method of the tables on the stress suite, safety layer on and off."""

from __future__ import annotations

from functools import partial

from dct.analysis.loaders import run_recipe
from dct.controllers.factory import build_controller, make_controller
from dct.loops.stress import STRESS_CONDITIONS, stress_rows
from dct.policies.load import load_shipped_controller
from dct.report.markdown import md_table
from dct.report.rows import ReportInputs, Row

STRESS_BACKEND = "numpy"  # the bit-exact twin of the SUMO backend: the suite in seconds per method


def _cell(x: float | None, spec: str) -> str:
    return "—" if x is None else f"{x:{spec}}"


def method_stress_rows(row: Row) -> list[dict]:
    """The suite's rows of one report row (a method or variant without other axis values), with each
    episode's record; [] when it has no finished eval run or, for a learner, no training run."""
    if not row.eval_runs or not row.plain:
        return []
    recipe = run_recipe(row.eval_runs[0])
    if recipe is None:
        return []
    if not recipe.is_learning:
        build = make_controller
    elif row.train_runs:
        build = partial(build_controller, source=row.train_runs[0])
    elif row.policies:  # a shipped policy stands in for the training
        build = partial(load_shipped_controller, row.policies[0])
    else:
        return []
    return stress_rows(recipe, build, label=row.label, backend=STRESS_BACKEND, keep_episodes=True)


def stress_results(inputs: ReportInputs) -> dict[str, list[dict]]:
    """Row key -> method_stress_rows, run once per report (the stress and fair sections share them);
    {} unless the report was asked for the stress suite."""
    if not inputs.stress:
        return {}
    if inputs.stress_results is None:
        inputs.stress_results = {row.key: method_stress_rows(row) for row in inputs.rows}
    return inputs.stress_results


def stress_view(rows: list[dict]) -> dict | None:
    """A run_metrics-like record of one method's stress episodes with the safety layer on (as the
    methods run in the tables), every condition pooled; None without any."""
    episodes = [ep for r in rows if r["safety"] for ep in r.get("records", [])]
    return {"per_episode": episodes} if episodes else None


def stress_section(inputs: ReportInputs) -> list[str]:
    """Collisions, worst min gap and TTC and the share of steps the layer cut, per method x condition x layer."""
    if not inputs.stress:
        return []
    out = ["## Stress suite: emergency brakes × radio failures", "",
           f"Each method's recipe with the stress leaders and its own eval leaders, under "
           f"{', '.join(STRESS_CONDITIONS)}, with the safety layer on and off (`dct stress`; "
           f"{STRESS_BACKEND} backend). Collisions count colliding CAVs (collided episodes in brackets); min gap "
           "and min TTC are the worst over the episodes; cut % is the mean share of steps the layer changed the "
           "command. A learner is judged at its training run's last checkpoint.", ""]  # fmt: skip
    lines = []
    results = stress_results(inputs)
    for row in inputs.rows:
        for r in results.get(row.key, []):
            lines.append([r["method"], r["condition"], "on" if r["safety"] else "off", str(r["episodes"]),
                          f"{r['collisions']} ({r['collided_episodes']})", _cell(r["min_gap_m"], ".2f"),
                          _cell(r["min_ttc_s"], ".2f"), _cell(r["intervention_pct"], ".2f")])  # fmt: skip
    if not lines:
        return out + ["No finished method to stress.", ""]
    header = ["Method", "Condition", "Safety", "Episodes", "Collisions", "Min gap [m]", "Min TTC [s]", "Cut %"]
    return out + md_table(header, lines)
