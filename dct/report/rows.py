"""What the sweeps hold: the report's rows (a method, pooled over seeds x episodes) and their metrics."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from dct.analysis.loaders import load_traces, run_label, run_recipe, traces_metrics
from dct.analysis.metrics import pool_run_metrics
from dct.core.errors import RunCorrupt, RunNotFound
from dct.registry import Run, find_run, run_damage
from dct.report.labels import METHOD_LABELS, METHODS, label, method_order
from dct.sweep import SweepState, format_value


@dataclass
class Row:
    """One row of the tables: a method (and any non-seed axis values) pooled over seeds x episodes."""

    key: str
    method: str
    label: str
    variant: str | None = None  # an algo_files variant of the method (`tuned`, `default`), None for plain
    plain: bool = True  # no axis value besides seed and algo: the method as its recipe has it
    eval_runs: list[Run] = field(default_factory=list)
    train_runs: list[Run] = field(default_factory=list)
    policies: list = field(default_factory=list)  # ShippedPolicy standing in for a training (--trained-from policies)
    metrics: dict | None = None  # run_metrics over every episode of eval_runs
    per_run: list[tuple[str, dict]] = field(default_factory=list)  # (run label as `dct compare`, metrics)
    trace: object | None = None  # one episode on the held-in profile, for the traces figure


@dataclass
class ReportInputs:
    """Everything the sections read: the sweeps, their rows with metrics loaded, where figures go."""

    states: list[SweepState]
    runs_dir: Path
    out_dir: Path
    rows: list[Row]
    profile: str | None  # the held-in eval profile of the traces figure
    stress: bool = False  # run every method on the stress suite (the stress section)
    damage: list = field(default_factory=list)  # LogDamage of every damaged eval log read
    loaded: dict[str, dict] = field(default_factory=dict)  # run id -> run_metrics: each log read once
    stress_results: dict[str, list[dict]] | None = None  # row key -> stress_rows, once per report
    fair: dict | None = None  # the fair table's summary_data, once its section ran

    def run_metrics(self, run: Run, keep: Callable[[list], None] | None = None) -> dict:
        """The run's run_metrics, its log read (and any damage noted) only the first time; `keep` sees
        the episodes when they are read."""
        if run.id not in self.loaded:
            traces, damage = load_traces(run, topics=())
            if damage is not None:
                self.damage.append(damage)
            if keep is not None:
                keep(traces)
            self.loaded[run.id] = traces_metrics(run, traces)
        return self.loaded[run.id]

    def rows_of(self, methods: Sequence[str]) -> list[Row]:
        """The rows of these methods, in the order given."""
        return [r for m in methods for r in self.rows if r.method == m]

    @property
    def present(self) -> list[tuple[str, dict]]:
        """(label, metrics) of the rows that have metrics."""
        return [(r.label, r.metrics) for r in self.rows if r.metrics is not None]


def find_or_none(runs_dir: Path, run_id: str | None, skipped: list[str] | None = None) -> Run | None:
    """The run, or None when it is gone; a corrupt run, or a done one whose log or metrics are damaged
    (registry.run_damage), is None too, with why appended to `skipped` (the report says it, never
    drops a run silently)."""
    if not run_id:
        return None
    try:
        run = find_run(runs_dir, run_id)
    except RunCorrupt as exc:
        if skipped is not None:
            skipped.append(f"skipped {exc}")
        return None
    except RunNotFound:
        return None
    if skipped is not None:
        try:
            why = run_damage(run.dir, run.info, set(os.listdir(run.dir)))
        except OSError as exc:
            why = f"the run folder cannot be listed: {exc.strerror}"
        if why:
            skipped.append(f"skipped run {run.id}: {why}")
            return None
    return run


def _method_of(state: SweepState, cell: dict) -> str:
    algo = state.recipes(cell["key"])[1].get("algo") or {}
    return algo.get("name", "?") if isinstance(algo, dict) else "?"


def _row_key(state: SweepState, cell: dict, method: str) -> tuple[str, str, str | None, bool]:
    """(key, label, variant, plain): the method, its algo_files variant (`PATH CACC tuned`), and every
    axis value except seed and algo."""
    extra = {k: v for k, v in {**cell["values"], **cell["eval_values"]}.items() if k not in ("seed", "algo")}
    parts = [f"{k}={format_value(v)}" for k, v in extra.items()]
    variant = state.spec.algo_variant(cell["values"].get("algo"))
    name = label(method) + (f" {variant}" if variant else "")
    suffix = f" ({', '.join(parts)})" if parts else ""
    return f"{method}{'@' + variant if variant else ''}|{'|'.join(parts)}", name + suffix, variant, not parts


def collect_rows(states: Sequence[SweepState], runs_dir: Path, skipped: list[str] | None = None) -> list[Row]:
    """Rows of the tables from the `tables` sweeps: every method of recipes/paper/ appears (empty
    rows are "not run"), then any other method or condition found. A row that sweeps of two names both
    fill is one row per sweep name, its label naming it; sweeps of one name (e.g. a spec's seeds run as
    two sweeps) fill one row."""
    tables = [s for s in states if s.spec.role == "tables"]
    found = [(state, cell, _row_key(state, cell, _method_of(state, cell))) for state in tables for cell in state.cells]
    sweeps_of: dict[str, set[str]] = {}
    for state, _, (key, *_rest) in found:
        sweeps_of.setdefault(key, set()).add(state.spec.name)
    rows: dict[str, Row] = {}
    for state, cell, (key, row_label, variant, plain) in found:
        method = _method_of(state, cell)
        if len(sweeps_of[key]) > 1:
            key, row_label = f"{state.spec.name}|{key}", f"{row_label} [{state.spec.name}]"
        row = rows.setdefault(key, Row(key, method, row_label, variant, plain))
        if cell["status"] == "done" and (run := find_or_none(runs_dir, cell["run"], skipped)) is not None:
            row.eval_runs.append(run)
        group = state.groups.get(cell["group"], {})
        train = find_or_none(runs_dir, group.get("train_run")) if group.get("learning") else None
        if train is not None and all(t.id != train.id for t in row.train_runs):
            row.train_runs.append(train)
        policy = shipped_or_none(group) if group.get("learning") else None
        if policy is not None and all(p.name != policy.name for p in row.policies):
            row.policies.append(policy)
    for method in METHODS:
        if not any(r.method == method for r in rows.values()):
            rows[method] = Row(method, method, METHOD_LABELS[method])
    return sorted(rows.values(), key=lambda r: (method_order(r.method), r.key))


def shipped_or_none(group: dict):
    """The shipped policy a sweep group reuses for its training (`--trained-from policies`), or None
    (none, or no longer readable here)."""
    from dct.core.errors import PolicyError
    from dct.policies.catalog import locate_policy

    if not group.get("policy"):
        return None
    try:
        ref = group["policy"]
        return locate_policy(ref["name"], ref.get("folder"), ref.get("sha256"))
    except PolicyError:
        return None


def held_in_profile(rows: Sequence[Row]) -> str | None:
    """The first eval profile that is also a training profile (held in), else the first eval profile."""
    for row in rows:
        for run in row.eval_runs:
            recipe = run_recipe(run)
            if recipe is None:
                continue
            for name in recipe.eval.profiles:
                if name in recipe.leader.profiles:
                    return name
            return recipe.eval.profiles[0] if recipe.eval.profiles else None
    return None


def load_row_metrics(inputs: ReportInputs) -> None:
    """Fill each row's per-run metrics (each log read once), its pooled metrics (the runs' episode
    records together, nothing computed twice) and one trace on the held-in profile."""
    for row in inputs.rows:

        def keep(traces: list, row: Row = row) -> None:
            if row.trace is None and traces:
                row.trace = next((t for t in traces if t.profile == inputs.profile), traces[0])

        row.per_run = [(run_label(run), inputs.run_metrics(run, keep)) for run in row.eval_runs]
        row.metrics = pool_run_metrics([rm for _, rm in row.per_run])


def gather(states: Sequence[SweepState], runs_dir: Path, out_dir: Path, stress: bool = False) -> ReportInputs:
    """The rows of the sweeps with every metric loaded."""
    skipped: list[str] = []
    rows = collect_rows(states, runs_dir, skipped)
    inputs = ReportInputs(list(states), runs_dir, out_dir, rows, held_in_profile(rows), stress=stress)
    inputs.damage.extend(skipped)  # said with the damaged logs: one warning line
    load_row_metrics(inputs)
    return inputs
