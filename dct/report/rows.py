"""What the sweeps hold: the report's rows (a method, pooled over seeds x episodes) and their metrics."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from dct.errors import RunNotFound
from dct.loaders import load_traces, run_label, run_recipe, traces_metrics
from dct.registry import Run, find_run
from dct.report.labels import METHOD_LABELS, METHODS, label, method_order
from dct.sweep import SweepState, format_value


@dataclass
class Row:
    """One row of the tables: a method (and any non-seed axis values) pooled over seeds x episodes."""

    key: str
    method: str
    label: str
    eval_runs: list[Run] = field(default_factory=list)
    train_runs: list[Run] = field(default_factory=list)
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

    def rows_of(self, methods: Sequence[str]) -> list[Row]:
        """The rows of these methods, in the order given."""
        return [r for m in methods for r in self.rows if r.method == m]

    @property
    def present(self) -> list[tuple[str, dict]]:
        """(label, metrics) of the rows that have metrics."""
        return [(r.label, r.metrics) for r in self.rows if r.metrics is not None]


def find_or_none(runs_dir: Path, run_id: str | None) -> Run | None:
    if not run_id:
        return None
    try:
        return find_run(runs_dir, run_id)
    except RunNotFound:
        return None


def _method_of(state: SweepState, cell: dict) -> str:
    algo = state.recipes(cell["key"])[1].get("algo") or {}
    return algo.get("name", "?") if isinstance(algo, dict) else "?"


def _row_key(state: SweepState, cell: dict, method: str, several: bool) -> tuple[str, str]:
    """(key, label): the method plus every axis value except seed and algo; the sweep when several."""
    extra = {k: v for k, v in {**cell["values"], **cell["eval_values"]}.items() if k not in ("seed", "algo")}
    parts = [f"{k}={format_value(v)}" for k, v in extra.items()]
    if several:
        parts.insert(0, state.spec.name)
    suffix = f" ({', '.join(parts)})" if parts else ""
    return f"{method}|{'|'.join(parts)}", label(method) + suffix


def collect_rows(states: Sequence[SweepState], runs_dir: Path) -> list[Row]:
    """Rows of the tables from the `tables` sweeps: every method of recipes/paper/ appears (empty
    rows are "not run"), then any other method or condition found."""
    tables = [s for s in states if s.spec.role == "tables"]
    several = len(tables) > 1
    rows: dict[str, Row] = {}
    for state in tables:
        for cell in state.cells:
            method = _method_of(state, cell)
            key, row_label = _row_key(state, cell, method, several)
            row = rows.setdefault(key, Row(key, method, row_label))
            if cell["status"] == "done" and (run := find_or_none(runs_dir, cell["run"])) is not None:
                row.eval_runs.append(run)
            group = state.groups.get(cell["group"], {})
            train = find_or_none(runs_dir, group.get("train_run")) if group.get("learning") else None
            if train is not None and all(t.id != train.id for t in row.train_runs):
                row.train_runs.append(train)
    for method in METHODS:
        if not any(r.method == method for r in rows.values()):
            rows[method] = Row(method, method, METHOD_LABELS[method])
    return sorted(rows.values(), key=lambda r: (method_order(r.method), r.key))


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


def load_row_metrics(rows: Sequence[Row], profile: str | None) -> None:
    """Fill each row's pooled metrics, per-run metrics and one trace (episodes are loaded per row)."""
    for row in rows:
        pooled = []
        for run in row.eval_runs:
            traces, _ = load_traces(run, topics=())
            row.per_run.append((run_label(run), traces_metrics(run, traces)))
            pooled.extend(traces)
            if row.trace is None:
                row.trace = next((t for t in traces if t.profile == profile), traces[0])
        if pooled:
            row.metrics = traces_metrics(row.eval_runs[0], pooled)


def gather(states: Sequence[SweepState], runs_dir: Path, out_dir: Path, stress: bool = False) -> ReportInputs:
    """The rows of the sweeps with every metric loaded."""
    rows = collect_rows(states, runs_dir)
    profile = held_in_profile(rows)
    load_row_metrics(rows, profile)
    return ReportInputs(list(states), runs_dir, out_dir, rows, profile, stress)
