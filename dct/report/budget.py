"""The report's "Sweeps and budget" section: each sweep's cells, trainings and evaluation setting."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from dct.analysis.loaders import describe_resumes, resume_history, run_recipe
from dct.report.markdown import NOT_RUN
from dct.report.rows import ReportInputs, Row, find_or_none, shipped_or_none
from dct.sweep import SweepState


def _recorded_wall_s(policy) -> float | None:
    """The training seconds a shipped policy's training recorded (its own clock), or None."""
    wall_s = (policy.meta.get("training") or {}).get("wall_s") if policy is not None else None
    return float(wall_s) if isinstance(wall_s, int | float) else None


def _training_line(group: str, info: dict, runs_dir: Path, policy=None) -> str:
    """One learning group's line; `policy`: the shipped policy standing in for its training
    (shipped_or_none(info), located once by the caller)."""
    if info.get("policy"):
        if policy is None:
            return f"  - training {group}: shipped policy `{info['policy']['name']}` (not readable here)"
        source = policy.meta.get("source_run")
        where = "" if find_or_none(runs_dir, source) is not None else " (not in this registry)"
        resumed = describe_resumes((policy.meta.get("training") or {}).get("resumes") or [])
        wall_s = _recorded_wall_s(policy)
        wall = "" if wall_s is None else f", {wall_s / 60:.1f} min of training"
        return (f"  - training {group}: shipped policy `{policy.name}`, {policy.meta['env_steps']} env steps{wall}, "
                f"trained as run `{source}`{where}{resumed}")  # fmt: skip
    train = find_or_none(runs_dir, info.get("train_run"))
    if train is None:
        if info.get("train_status") == "running":  # the sweep records its run id when the training ends
            return f"  - training {group}: running"
        return f"  - training {group}: {NOT_RUN}" + (f" (to continue {info['reused_from']})" if info.get("start_from") else "")
    recipe = run_recipe(train)
    steps = train.info.get("env_steps")
    total = recipe.train.total_steps if recipe is not None else "?"
    origin = info.get("reused_from")
    reused = "" if not origin else f", from {origin}" if info.get("start_from") else f", reused from sweep {origin}"
    resumed = describe_resumes(resume_history(train))
    return f"  - training {group}: `{train.id}` {train.status}, {steps} of {total} env steps{reused}{resumed}"


def _sweep_lines(state: SweepState, runs_dir: Path) -> list[str]:
    counts = ", ".join(f"{n} {s}" for s, n in sorted(state.counts().items()))
    out = [f"- `{state.id}` ({state.spec.role}, {state.data.get('sweep_file')}): "
           f"{len(state.cells)} cells: {counts}; status {state.data.get('status')}"]  # fmt: skip
    if state.spec.overrides:
        out.append(f"  - set for every cell: `{json.dumps(state.spec.overrides)}`")
    for name, section in state.spec.algo_files.items():  # the gains each variant ran with (sweep.json's copy)
        out.append(f"  - algo `{name}`: `{json.dumps(section)}`")
    learning = [(g, info, shipped_or_none(info)) for g, info in state.groups.items() if info.get("learning")]
    out += [_training_line(g, info, runs_dir, policy) for g, info, policy in learning]
    walls_s = [_recorded_wall_s(policy) for _, _, policy in learning]
    if learning and all(w is not None for w in walls_s):
        out.append(f"  - training time, all {len(learning)} trainings together: {sum(walls_s) / 3600:.1f} core-hours "
                   "(each run's own training clock, summed over its segments, under whatever load it ran)")  # fmt: skip
    for cell in state.cells:
        if cell["status"] != "done":
            out.append(f"  - cell {cell['key']}: {cell['status']}" + (
                f" ({cell['error']})" if cell.get("error") else ""))  # fmt: skip
    return out


def _setting_line(rows: Sequence[Row]) -> str:
    for row in rows:
        for run in row.eval_runs:
            r = run_recipe(run)
            if r is not None:
                return (f"Evaluation setting (first run): backend {r.sim.backend}, channel {r.channel.model}, "
                        f"{len(r.eval.profiles)} profile(s) x {len(r.eval.seeds)} seed(s) per run, "
                        f"{r.leader.window_steps}-step episodes.")  # fmt: skip
    return f"Evaluation setting: {NOT_RUN}."


def budget_section(inputs: ReportInputs) -> list[str]:
    out = ["## Sweeps and budget", ""]
    for state in inputs.states:
        out += _sweep_lines(state, inputs.runs_dir)
    return out + ["", _setting_line(inputs.rows), ""]
