"""Sweeps: a grid of cells (each an ordinary registry run) run by local processes or Ray, with resume.

A sweep file names a base recipe and the axes to vary:

    name: paper                      # slug: sweep ids are <yyyymmdd-hhmmss>-<name>-<6 hex>
    base: ../paper/dct-marl.yaml     # a recipe, relative to the sweep file
    role: tables                     # tables (Tables II/III, figures) | robustness (the loss x delay grid)
    axes:                            # field path -> values; the cells are their cartesian product
      algo: [dct-marl, dwoc]         # `algo` takes method names ({name: X} replaces the section whole)
      seed: [0, 1, 2]                #   or mappings (a whole algo section)
    eval_axes:                       # varied at evaluation only: cells that differ only here share
      channel.abstract.loss.p: [0.0, 0.2]   # one training run
    set: {train.total_steps: 200000} # applied to every cell (train and eval) before the axes
    eval_overrides: {channel.model: abstract}  # applied to the evaluation recipe of every cell

A cell of a learning method = train (one run per distinct `axes` point) then evaluate the trained policy
(one eval run); a cell of a classical controller = one eval run. Every run is tagged in its run.json
(`tags: {sweep, cell, group, role, axes}`), and runs/sweeps/<sweep-id>/sweep.json lists the cells,
their status and run ids (only the parent process writes it, atomically). The registry is the source of
truth on resume: a cell whose tagged eval run is done counts as done even if sweep.json missed it.
Each cell's recipe is named `<sweep name>-<algo name>`.
"""

from __future__ import annotations

import copy
import datetime as dt
import itertools
import json
import os
import queue as queue_mod
import re
import secrets
import signal
import socket
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from dct.errors import DctError, RecipeError, RunNotFound
from dct.recipe import load_recipe_dict, parse_yaml, recipe_from_dict

SWEEPS_SUBDIR = "sweeps"  # runs/sweeps/<id>/sweep.json: list_runs skips it (no run.json inside)
STOP_GRACE_S = 60.0  # after a stop, how long running cells get to finish their logs and checkpoints
PROGRESS_EVERY_S = 0.25  # children batch progress events so the queue carries a few per second
_ID_CHARS = re.compile(r"^[A-Za-z0-9._-]+$")
_FIELD_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_EVAL_FORBIDDEN = ("algo", "name")  # a trained policy is evaluated with the method it was trained as


class SweepNotFound(RunNotFound):
    """No sweep matches the given id or prefix."""


# --------------------------------------------------------------------------- the sweep file
class SweepSpec(BaseModel):
    """One sweep file: a base recipe, the axes of the grid, and the overrides every cell shares."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    name: str = Field(..., pattern=r"^[a-z0-9][a-z0-9_.-]{0,39}$", description="slug used in the sweep id")
    description: str = Field("", description="free text, copied into the report")
    base: str = Field(..., description="base recipe path, relative to the sweep file")
    role: Literal["tables", "robustness"] = Field(
        "tables", description="what the report makes of it: tables and figures, or the robustness grid"
    )
    axes: dict[str, list[Any]] = Field(default_factory=dict, description="field path -> values (training)")
    eval_axes: dict[str, list[Any]] = Field(
        default_factory=dict, description="field path -> values applied at evaluation only"
    )
    overrides: dict[str, Any] = Field(default_factory=dict, alias="set", description="every cell")
    eval_overrides: dict[str, Any] = Field(default_factory=dict, description="every cell's evaluation")

    @field_validator("axes", "eval_axes", "overrides", "eval_overrides")
    @classmethod
    def _paths(cls, value: dict) -> dict:
        for path in value:
            if not _FIELD_PATH.match(path):
                raise ValueError(f"{path!r} is not a field path like channel.impair.loss.p")
            if path == "name":
                raise ValueError("the recipe name is set by the sweep (<sweep name>-<algo name>)")
        return value

    @field_validator("axes", "eval_axes")
    @classmethod
    def _values(cls, value: dict) -> dict:
        for path, values in value.items():
            if not values:
                raise ValueError(f"axis {path} has no values")
            keys = [format_value(v) for v in values]
            if len(set(keys)) != len(keys):
                raise ValueError(f"axis {path} repeats a value")
        return value

    @model_validator(mode="after")
    def _disjoint(self) -> SweepSpec:
        both = set(self.axes) & set(self.eval_axes)
        if both:
            raise ValueError(f"{', '.join(sorted(both))}: an axis is either in axes or in eval_axes")
        for path in (*self.eval_axes, *self.eval_overrides):
            if path.split(".")[0] in _EVAL_FORBIDDEN:
                raise ValueError(f"{path}: algo cannot change at evaluation (put it in axes)")
        return self


def format_value(value: Any) -> str:
    """An axis value as it appears in cell keys: strings bare, everything else compact JSON."""
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def cell_key(values: dict[str, Any]) -> str:
    """`algo=dwoc,seed=0`: the axis values of a cell in axis order ('base' for a grid without axes)."""
    return ",".join(f"{k}={format_value(v)}" for k, v in values.items()) or "base"


def _format_errors(exc: ValidationError, source: str) -> str:
    parts = [f"{'.'.join(str(p) for p in e['loc']) or '(top)'}: {e['msg']}" for e in exc.errors()]
    return f"{source}: " + "; ".join(parts)


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """`a.b=value` strings (value parsed as YAML) -> {path: value}."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise RecipeError(f"override {item!r}: expected KEY.PATH=VALUE")
        path, raw = (s.strip() for s in item.split("=", 1))
        if not _FIELD_PATH.match(path):
            raise RecipeError(f"override {item!r}: {path!r} is not a field path")
        out[path] = parse_yaml(raw, source=f"override {path}") if raw else None
    return out


def load_sweep_file(path: str | Path, overrides: list[str] | None = None) -> tuple[SweepSpec, dict, str]:
    """(spec, base recipe dict, sweep file text); `overrides` (`a.b=v`) join the file's `set`."""
    p = Path(path)
    if not p.is_file():
        raise RecipeError(f"sweep file not found: {p}")
    text = p.read_text()
    data = parse_yaml(text, source=str(p))
    if not isinstance(data, dict):
        raise RecipeError(f"{p}: a sweep file is a mapping (name, base, axes, ...)")
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise RecipeError(_format_errors(exc, str(p))) from None
    extra = parse_overrides(overrides)
    if extra:
        spec = spec.model_copy(update={"overrides": {**spec.overrides, **extra}})
    base = load_recipe_dict((p.parent / spec.base).resolve())
    return spec, base, text


# --------------------------------------------------------------------------- cells
@dataclass(frozen=True)
class Cell:
    """One point of the grid: its training-axis values (the group, shared by eval-axis siblings)."""

    index: int
    key: str
    group: str
    values: dict[str, Any]
    eval_values: dict[str, Any]

    @property
    def all_values(self) -> dict[str, Any]:
        return {**self.values, **self.eval_values}


def expand_cells(spec: SweepSpec) -> list[Cell]:
    """The cartesian product of axes x eval_axes, in file order (the last axis varies fastest)."""
    names, evals = list(spec.axes), list(spec.eval_axes)
    cells: list[Cell] = []
    for point in itertools.product(*spec.axes.values()):
        values = dict(zip(names, point, strict=True))
        for eval_point in itertools.product(*spec.eval_axes.values()):
            eval_values = dict(zip(evals, eval_point, strict=True))
            cells.append(Cell(len(cells), cell_key({**values, **eval_values}), cell_key(values), values, eval_values))
    return cells


def set_path(data: dict, path: str, value: Any) -> None:
    """Set a dotted field path in a nested dict, creating sections on the way."""
    keys = path.split(".")
    node = data
    for key in keys[:-1]:
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        if not isinstance(child, dict):
            raise RecipeError(f"{path}: {key!r} is not a section")
        node = child
    if path == "algo" and isinstance(value, str):
        value = {"name": value}  # a method name replaces the algo section whole (its defaults)
    node[keys[-1]] = copy.deepcopy(value)


def cell_recipes(spec: SweepSpec, base: dict, cell: Cell) -> tuple[dict, dict]:
    """(training recipe dict, evaluation recipe dict) of a cell, not yet validated."""
    data = copy.deepcopy(base)
    for path, value in spec.overrides.items():
        set_path(data, path, value)
    for path, value in cell.values.items():
        set_path(data, path, value)
    algo = data.get("algo")
    algo_name = algo.get("name") if isinstance(algo, dict) else None
    data["name"] = f"{spec.name}-{algo_name}" if isinstance(algo_name, str) else spec.name
    evaluation = copy.deepcopy(data)
    for path, value in {**spec.eval_overrides, **cell.eval_values}.items():
        set_path(evaluation, path, value)
    return data, evaluation


def validate_cells(spec: SweepSpec, base: dict) -> dict[str, bool]:
    """Validate every cell's recipes (schema and runnability); returns group -> learns. Raises
    RecipeError naming the first bad cell, before anything is written."""
    from dct.validate import check_recipe

    learning: dict[str, bool] = {}
    for cell in expand_cells(spec):
        train_dict, eval_dict = cell_recipes(spec, base, cell)
        try:
            train_recipe = recipe_from_dict(train_dict, source="recipe")
            eval_recipe = recipe_from_dict(eval_dict, source="eval recipe")
            check_recipe(eval_recipe)
            if train_recipe.is_learning:
                check_recipe(train_recipe)
        except DctError as exc:
            raise RecipeError(f"sweep {spec.name}, cell {cell.key}: {exc}") from None
        learning[cell.group] = train_recipe.is_learning
    return learning


def comparable_recipe(data: dict) -> dict:
    """A recipe's resolved form without its name: two training runs with equal forms are the same
    experiment (used to reuse another sweep's training)."""
    dump = recipe_from_dict(data).model_dump(mode="json")
    dump.pop("name", None)
    return dump


# --------------------------------------------------------------------------- sweep.json
def _now_iso() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def sweeps_dir(runs_dir: str | Path) -> Path:
    return Path(runs_dir) / SWEEPS_SUBDIR


class SweepState:
    """A sweep's folder and its sweep.json (spec, base recipe, groups, cells, commands)."""

    def __init__(self, sweep_dir: Path, data: dict):
        self.dir = Path(sweep_dir)
        self.data = data
        self.spec = SweepSpec.model_validate(data["spec"])
        self._cells = {c.key: c for c in expand_cells(self.spec)}

    @property
    def id(self) -> str:
        return self.data["id"]

    @property
    def path(self) -> Path:
        return self.dir / "sweep.json"

    @property
    def cells(self) -> list[dict]:
        return self.data["cells"]

    @property
    def groups(self) -> dict[str, dict]:
        return self.data["groups"]

    def cell(self, key: str) -> Cell:
        return self._cells[key]

    def recipes(self, key: str) -> tuple[dict, dict]:
        return cell_recipes(self.spec, self.data["base_recipe"], self._cells[key])

    def save(self) -> None:
        self.data["updated"] = _now_iso()
        _write_json_atomic(self.path, self.data)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.cells:
            out[c["status"]] = out.get(c["status"], 0) + 1
        return out

    def __repr__(self) -> str:
        return f"SweepState({self.id!r}, {self.counts()})"


def create_sweep(
    sweep_file: str | Path, runs_dir: str | Path, overrides: list[str] | None = None,
    trained_from: str | None = None,
) -> SweepState:
    """Validate a sweep file and every cell, then create runs/sweeps/<id>/ with sweep.json (atomic:
    nothing is written when a cell is invalid). `trained_from`: reuse that sweep's finished training
    runs for cells whose training recipe is the same experiment."""
    spec, base, text = load_sweep_file(sweep_file, overrides)
    learning = validate_cells(spec, base)
    source = open_sweep(runs_dir, trained_from) if trained_from else None
    root = sweeps_dir(runs_dir)
    root.mkdir(parents=True, exist_ok=True)
    created = dt.datetime.now(dt.UTC)
    data: dict[str, Any] = {
        "id": None,
        "name": spec.name,
        "created": _now_iso(),
        "updated": None,
        "status": "pending",
        "sweep_file": str(sweep_file),
        "sweep_text": text,
        "spec": spec.model_dump(mode="json", by_alias=True),
        "base_recipe": base,
        "cli_overrides": list(overrides or []),
        "trained_from": source.id if source else None,
        "commands": [],
        "groups": {},
        "cells": [],
    }
    for cell in expand_cells(spec):
        learns = learning[cell.group]
        if cell.group not in data["groups"]:
            data["groups"][cell.group] = {
                "values": cell.values, "learning": learns, "train_run": None,
                "train_status": "pending" if learns else None, "reused_from": None, "error": None,
            }  # fmt: skip
        data["cells"].append(
            {"index": cell.index, "key": cell.key, "group": cell.group, "values": cell.values,
             "eval_values": cell.eval_values, "learning": learns, "status": "pending", "run": None,
             "error": None, "started": None, "ended": None}
        )  # fmt: skip
    state = SweepState(root, data)
    if source is not None:
        link_training(state, source, runs_dir)
    for _ in range(100):
        data["id"] = f"{created:%Y%m%d-%H%M%S}-{spec.name}-{secrets.token_hex(3)}"
        try:
            (root / data["id"]).mkdir()
        except FileExistsError:
            continue
        state.dir = root / data["id"]
        (state.dir / "sweep.yaml").write_text(text)
        state.save()
        return state
    raise DctError(f"could not find a free sweep id in {root}")


def find_sweep_dir(runs_dir: str | Path, id_or_prefix: str) -> Path:
    """The folder of the sweep with this id, or the only one whose id starts with it."""
    key = (id_or_prefix or "").strip()
    if not key or key.startswith(".") or not _ID_CHARS.match(key):
        raise SweepNotFound(f"not a sweep id: {id_or_prefix!r}")
    root = sweeps_dir(runs_dir)
    if (root / key / "sweep.json").is_file():
        return root / key
    candidates = root.iterdir() if root.is_dir() else []
    found = sorted(p for p in candidates if p.name.startswith(key) and (p / "sweep.json").is_file())
    if not found:
        raise SweepNotFound(f"no sweep matches {key!r} in {root}/")
    if len(found) > 1:
        raise SweepNotFound(f"{key!r} matches {len(found)} sweeps: {', '.join(p.name for p in found[:10])}")
    return found[0]


def open_sweep(runs_dir: str | Path, id_or_prefix: str) -> SweepState:
    sweep_dir = find_sweep_dir(runs_dir, id_or_prefix)
    try:
        data = json.loads((sweep_dir / "sweep.json").read_text())
        return SweepState(sweep_dir, data)
    except (OSError, ValueError, KeyError, ValidationError) as exc:
        raise DctError(f"sweep {sweep_dir.name}: sweep.json cannot be read: {exc}") from None


def list_sweeps(runs_dir: str | Path) -> list[SweepState]:
    """Every readable sweep, newest first."""
    root = sweeps_dir(runs_dir)
    out = []
    for p in sorted(root.iterdir(), reverse=True) if root.is_dir() else []:
        try:
            out.append(SweepState(p, json.loads((p / "sweep.json").read_text())))
        except (OSError, ValueError, KeyError, ValidationError):
            continue
    return out


def link_training(state: SweepState, source: SweepState, runs_dir: str | Path) -> int:
    """Point learning groups of `state` at `source`'s finished training runs of the same experiment;
    returns how many were linked."""
    from dct.registry import find_run

    finished: dict[str, str] = {}
    for group, info in source.groups.items():
        if not info.get("learning") or not info.get("train_run"):
            continue
        try:
            if find_run(runs_dir, info["train_run"]).status != "done":
                continue
        except RunNotFound:
            continue
        key = next(c["key"] for c in source.cells if c["group"] == group)
        finished[json.dumps(comparable_recipe(source.recipes(key)[0]), sort_keys=True)] = info["train_run"]
    linked = 0
    for group, info in state.groups.items():
        if not info["learning"]:
            continue
        key = next(c["key"] for c in state.cells if c["group"] == group)
        run_id = finished.get(json.dumps(comparable_recipe(state.recipes(key)[0]), sort_keys=True))
        if run_id:
            info.update(train_run=run_id, train_status="done", reused_from=source.id)
            linked += 1
    return linked


def reconcile(state: SweepState, runs_dir: str | Path) -> None:
    """Bring sweep.json in line with the registry: tagged runs that finished count (a killed parent may
    not have recorded them); a training run that was interrupted is remembered for resuming."""
    from dct.registry import list_runs

    by_key = {c["key"]: c for c in state.cells}
    rows = [r for r in list_runs(runs_dir) if (r.get("tags") or {}).get("sweep") == state.id]
    for row in sorted(rows, key=lambda r: r.get("created") or ""):  # newest last: it wins
        tags = row["tags"]
        if tags.get("role") == "eval" and (cell := by_key.get(tags.get("cell"))) is not None:
            if row["status"] == "done":
                cell.update(status="done", run=row["id"], error=None)
        elif tags.get("role") == "train" and (group := state.groups.get(tags.get("group"))) is not None:
            if group.get("train_status") == "done" and group.get("train_run") != row["id"]:
                continue
            if row["status"] == "done":
                group.update(train_run=row["id"], train_status="done", error=None)
            else:
                group.update(train_run=row["id"], train_status="interrupted")
    for cell in state.cells:
        if cell["status"] == "running":  # its process is gone: this call owns the sweep now
            cell["status"] = "interrupted"
    for group in state.groups.values():
        if group.get("train_status") == "running":
            group["train_status"] = "interrupted"


# --------------------------------------------------------------------------- the worker side
class _Reporter:
    """The progress callback handed to train/evaluate in a child: batches advances into queue events."""

    def __init__(self, events, job_id: str):
        self.events, self.job_id = events, job_id
        self.pending, self.info, self.last = 0, None, 0.0

    def __call__(self, n: int = 1, **fields) -> None:
        self.pending += int(n)
        if fields.get("info") is not None:
            self.info = fields["info"]
        if time.monotonic() - self.last >= PROGRESS_EVERY_S:
            self.flush()

    def flush(self) -> None:
        if self.pending or self.info is not None:
            self.events.put(("progress", self.job_id, self.pending, self.info))
        self.pending, self.info, self.last = 0, None, time.monotonic()


def _limit_threads(threads: int) -> None:
    # several cells share the machine: one BLAS/torch pool per cell sized to its share of the cores
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)


def _torch_threads(threads: int) -> None:
    import torch

    torch.set_num_threads(max(1, threads))


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _watch_parent(parent_pid: int) -> None:
    """Stop this cell (SIGTERM to itself) when the sweep process that started it dies, even by SIGKILL:
    the cell then finishes its log as interrupted instead of running on unrecorded."""
    while True:
        time.sleep(0.25)
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGTERM)
            return


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0][:500]


def run_job(job: dict, events) -> str:
    """Run one job (a training run or one cell's evaluation) and report through `events` (anything
    with put()). Returns the job's final status. Runs in a child process or a Ray task."""
    _limit_threads(job.get("threads", 1))
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise_interrupt)
    if job.get("parent_pid"):
        threading.Thread(target=_watch_parent, args=(job["parent_pid"],), daemon=True).start()
    end = {"status": "failed", "run": None, "error": None}
    try:
        if job["kind"] == "train":
            end.update(_train_job(job, events))
        else:
            end.update(_eval_job(job, events))
    except KeyboardInterrupt:
        end.update(status="interrupted", error="interrupted")
    except Exception as exc:  # a failed cell must not take the sweep down: it is recorded and reported
        end.update(status="failed", error=_error_text(exc))
        log_dir = Path(job["sweep_dir"]) / "errors"
        log_dir.mkdir(parents=True, exist_ok=True)
        name = re.sub(r"[^A-Za-z0-9._=,-]", "_", job["id"])[:150]
        (log_dir / f"{name}.txt").write_text(traceback.format_exc())
    if job.get("parent_pid") and os.getppid() != job["parent_pid"] and hasattr(events, "cancel_join_thread"):
        events.cancel_join_thread()  # nobody reads the queue any more: do not wait on it at exit
    events.put(("end", job["id"], end))
    return end["status"]


def _train_job(job: dict, events) -> dict:
    import inspect

    from dct.registry import find_run
    from dct.train import load_checkpoint, train

    _torch_threads(job.get("threads", 1))
    recipe = recipe_from_dict(job["recipe"], source=f"group {job['group']}")
    reporter = _Reporter(events, job["id"])
    resume, start = None, 0
    if job.get("resume_run"):
        try:
            candidate = find_run(job["runs_dir"], job["resume_run"])
            start, _ = load_checkpoint(candidate)
            resume = candidate
        except DctError:
            resume, start = None, 0  # nothing usable to resume from: train afresh
    tags = job["tags"]
    kwargs = {"tags": tags} if "tags" in inspect.signature(train).parameters else {}
    events.put(("start", job["id"], recipe.train.total_steps, "train"))
    if start:
        reporter(start)
    run = train(recipe, job["runs_dir"], recipe_text=job["recipe_text"], resume=resume, progress=reporter, **kwargs)
    reporter.flush()
    if run.info.get("tags") != tags:
        run.update(tags=tags)
    return {"status": "done" if run.status == "done" else "interrupted", "run": run.id}


def _eval_job(job: dict, events) -> dict:
    from dct.evaluate import evaluate, total_eval_steps
    from dct.registry import find_run

    recipe = recipe_from_dict(job["recipe"], source=f"cell {job['key']}")
    parent = None
    if recipe.is_learning:
        from dct.agents.policy import load_policy_controller

        _torch_threads(job.get("threads", 1))
        source = find_run(job["runs_dir"], job["train_run"])
        parent = source.id
        controller = load_policy_controller(source, recipe)
    else:
        from dct.controllers.base import make_controller

        controller = make_controller(recipe)
    reporter = _Reporter(events, job["id"])
    total = total_eval_steps(recipe)
    events.put(("start", job["id"], total, "eval"))
    run = evaluate(
        recipe, job["runs_dir"], controller, recipe_text=job["recipe_text"], parent=parent, progress=reporter,
        tags=job["tags"], parallel_jobs=job.get("parallel_jobs", 1),
    )
    reporter.flush()
    return {"status": "done", "run": run.id}


def _process_main(job: dict, events) -> None:
    run_job(job, events)


# --------------------------------------------------------------------------- the parent side
class SweepDisplay(Protocol):
    """What the parent tells a progress display (the CLI renders it with rich)."""

    def job_started(self, job_id: str, label: str, total: int) -> None: ...

    def job_advanced(self, job_id: str, n: int, info: str | None) -> None: ...

    def job_finished(self, job_id: str, status: str) -> None: ...


class NullDisplay:
    def job_started(self, job_id: str, label: str, total: int) -> None:
        pass

    def job_advanced(self, job_id: str, n: int, info: str | None) -> None:
        pass

    def job_finished(self, job_id: str, status: str) -> None:
        pass


class _LocalBackend:
    """One spawned process per job (libsumo runs one simulation per process); events via an mp queue."""

    def __init__(self):
        import multiprocessing as mp

        self.ctx = mp.get_context("spawn")
        self.events = self.ctx.Queue()

    def cpus(self) -> int:
        return os.cpu_count() or 1

    def submit(self, job: dict):
        job = {**job, "parent_pid": os.getpid()}
        proc = self.ctx.Process(target=_process_main, args=(job, self.events), name=f"dct-{job['id']}"[:60])
        proc.start()
        return proc

    def poll(self, timeout_s: float) -> list:
        out = []
        try:
            out.append(self.events.get(timeout=timeout_s))
            while True:
                out.append(self.events.get_nowait())
        except queue_mod.Empty:
            pass
        return out

    def finished(self, proc) -> tuple[bool, str | None]:
        if proc.is_alive():
            return False, None
        proc.join()
        return True, f"worker process exited with code {proc.exitcode}"

    def cancel(self, proc) -> None:
        if proc.is_alive():
            os.kill(proc.pid, signal.SIGTERM)

    def kill(self, proc) -> None:
        if proc.is_alive():
            proc.kill()
            proc.join(5)

    def close(self) -> None:
        self.events.close()


class _RayBackend:
    """One Ray task per job (num_cpus=1, a fresh worker process each: max_calls=1); events via a Ray queue."""

    def __init__(self, address: str, n_cpus: int | None):
        try:
            import ray
            from ray.util.queue import Queue
        except ImportError:
            raise DctError("--ray needs Ray: pip install -e '.[ray]'") from None
        self.ray = ray
        self.started = False
        if not ray.is_initialized():
            try:
                if address == "local":
                    ray.init(num_cpus=n_cpus, include_dashboard=False, log_to_driver=False)
                else:
                    ray.init(address=address, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise DctError(f"--ray {address}: cannot start or reach Ray: {_error_text(exc)}") from None
            self.started = True
        self.events = Queue(actor_options={"num_cpus": 0})
        self.remote = ray.remote(num_cpus=1, max_calls=1, max_retries=0)(run_job)

    def cpus(self) -> int:
        return max(1, int(self.ray.cluster_resources().get("CPU", 1)))

    def submit(self, job: dict):
        return self.remote.remote(job, self.events)

    def poll(self, timeout_s: float) -> list:
        from ray.util.queue import Empty

        out = []
        try:
            out.append(self.events.get(timeout=timeout_s))
            size = self.events.size()
            if size:
                out.extend(self.events.get_nowait_batch(size))
        except Empty:
            pass
        return out

    def finished(self, ref) -> tuple[bool, str | None]:
        ready, _ = self.ray.wait([ref], timeout=0)
        if not ready:
            return False, None
        try:
            self.ray.get(ref)
        except Exception as exc:  # the task died (worker crash, cancellation)
            return True, _error_text(exc)
        return True, "the Ray task ended without reporting"

    def cancel(self, ref) -> None:
        self.ray.cancel(ref, force=False)

    def kill(self, ref) -> None:
        self.ray.cancel(ref, force=True)

    def close(self) -> None:
        try:
            self.ray.kill(self.events.actor)
        finally:
            if self.started:
                self.ray.shutdown()


def _recipe_text(state: SweepState, key: str, data: dict, phase: str) -> str:
    head = f"# sweep {state.id}, cell {key} ({phase}); generated from {state.data['sweep_file']}\n"
    return head + yaml.safe_dump(data, sort_keys=False)


def _cell_tags(state: SweepState, cell: dict) -> dict:
    return {"sweep": state.id, "cell": cell["key"], "group": cell["group"], "role": "eval",
            "axes": {**cell["values"], **cell["eval_values"]}}  # fmt: skip


class _Scheduler:
    """Runs the pending jobs of a sweep on a backend, at most `limit` at once, recording every end."""

    def __init__(self, state: SweepState, runs_dir: Path, backend, limit: int, display, threads: int):
        self.state, self.runs_dir, self.backend, self.limit = state, runs_dir, backend, limit
        self.display, self.threads = display, threads
        self.running: dict[str, tuple[Any, dict]] = {}
        self.ended: set[str] = set()
        self.stop = False
        self.pending = self._jobs()

    def _base_job(self, kind: str, job_id: str) -> dict:
        return {"kind": kind, "id": job_id, "sweep": self.state.id, "sweep_dir": str(self.state.dir.resolve()),
                "runs_dir": str(self.runs_dir.resolve()), "threads": self.threads,
                "parallel_jobs": self.limit}  # fmt: skip

    def _jobs(self) -> list[dict]:
        jobs = []
        todo = [c for c in self.state.cells if c["status"] != "done"]
        for group, info in self.state.groups.items():
            if info["learning"] and info["train_status"] != "done" and any(c["group"] == group for c in todo):
                key = next(c["key"] for c in todo if c["group"] == group)
                recipe, _ = self.state.recipes(key)
                job = self._base_job("train", f"train:{group}")
                job.update(group=group, recipe=recipe, recipe_text=_recipe_text(self.state, group, recipe, "train"),
                           resume_run=info.get("train_run"),
                           tags={"sweep": self.state.id, "group": group, "role": "train", "axes": info["values"]})
                jobs.append(job)
        for cell in todo:
            _, recipe = self.state.recipes(cell["key"])
            job = self._base_job("eval", f"eval:{cell['key']}")
            job.update(cell=cell["index"], key=cell["key"], group=cell["group"], recipe=recipe,
                       recipe_text=_recipe_text(self.state, cell["key"], recipe, "eval"),
                       tags=_cell_tags(self.state, cell))
            jobs.append(job)
        return jobs

    # -- state changes (the only writer of sweep.json)
    def _cell(self, index: int) -> dict:
        return self.state.cells[index]

    def _mark_started(self, job: dict) -> None:
        if job["kind"] == "train":
            self.state.groups[job["group"]]["train_status"] = "running"
        else:
            self._cell(job["cell"]).update(status="running", started=_now_iso(), error=None)
        self.state.save()

    def _mark_ended(self, job: dict, end: dict) -> None:
        self.ended.add(job["id"])
        if job["kind"] == "train":
            group = self.state.groups[job["group"]]
            group.update(train_status=end["status"], error=end.get("error"))
            if end.get("run"):
                group["train_run"] = end["run"]
        else:
            cell = self._cell(job["cell"])
            cell.update(status=end["status"], error=end.get("error"), ended=_now_iso())
            if end.get("run"):
                cell["run"] = end["run"]
        self.state.save()
        self.display.job_finished(job["id"], end["status"])

    def _readiness(self, job: dict) -> str:
        """ready | wait | blocked: an eval of a learning cell waits for its group's training."""
        if job["kind"] == "train" or not self.state.groups[job["group"]]["learning"]:
            return "ready"
        status = self.state.groups[job["group"]]["train_status"]
        if status == "done":
            return "ready"
        return "wait" if status in ("pending", "running") else "blocked"

    def _dispatch(self) -> None:
        for job in list(self.pending):
            if len(self.running) >= self.limit or self.stop:
                return
            readiness = self._readiness(job)
            if readiness == "wait":
                continue
            self.pending.remove(job)
            if readiness == "blocked":
                group = self.state.groups[job["group"]]
                status = "failed" if group["train_status"] == "failed" else "interrupted"
                self._cell(job["cell"]).update(status=status, error=f"training {group['train_status']}")
                self.state.save()
                continue
            if job["kind"] == "eval" and self.state.groups[job["group"]]["learning"]:
                job["train_run"] = self.state.groups[job["group"]]["train_run"]
            self._mark_started(job)
            self.running[job["id"]] = (self.backend.submit(job), job)

    def _handle(self, event: tuple) -> None:
        kind, job_id = event[0], event[1]
        if job_id not in self.running:
            return
        job = self.running[job_id][1]
        if kind == "start":
            label = job["key"] if job["kind"] == "eval" else job["group"]
            self.display.job_started(job_id, f"{event[3]} {label}", int(event[2]))
        elif kind == "progress":
            self.display.job_advanced(job_id, int(event[2]), event[3])
        elif kind == "end" and job_id not in self.ended:
            self._mark_ended(job, event[2])

    def _reap(self) -> None:
        for job_id, (handle, job) in list(self.running.items()):
            done, why = self.backend.finished(handle)
            if not done:
                continue
            for event in self.backend.poll(0.2):  # its last events may still be in flight
                self._handle(event)
            if job_id not in self.ended:
                self._mark_ended(job, {"status": "interrupted" if self.stop else "failed", "error": why})
            del self.running[job_id]

    def loop(self) -> None:
        """Dispatch, collect events, reap finished jobs, until everything ran or `stop` is set."""
        while (self.pending or self.running) and not self.stop:
            self._dispatch()
            if not self.running:
                if self.pending and not self.stop:
                    # only evaluations waiting on trainings that will not come: nothing can run any more
                    for job in self.pending:
                        self._cell(job["cell"]).update(status="interrupted", error="its training did not finish")
                    self.pending = []
                    self.state.save()
                break
            for event in self.backend.poll(0.1):
                self._handle(event)
            self._reap()

    def shutdown(self) -> None:
        """Stop: ask every running job to finish (SIGTERM / Ray cancel), wait, then force."""
        self.stop = True
        for handle, _ in self.running.values():
            self.backend.cancel(handle)
        deadline = time.monotonic() + STOP_GRACE_S
        while self.running and time.monotonic() < deadline:
            for event in self.backend.poll(0.1):
                self._handle(event)
            self._reap()
        for job_id, (handle, job) in list(self.running.items()):
            self.backend.kill(handle)
            self._mark_ended(job, {"status": "interrupted", "error": "killed after the stop grace period"})
            del self.running[job_id]


def _pid_alive(pid: int | None, host: str | None) -> bool:
    if not pid or host != socket.gethostname() or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _check_not_running(state: SweepState, runs_dir: Path) -> None:
    """Refuse to run a sweep whose previous process, or one of its cells, is still alive."""
    from dct.registry import list_runs

    if state.data.get("status") == "running" and _pid_alive(state.data.get("pid"), state.data.get("host")):
        raise DctError(f"sweep {state.id} is still running (pid {state.data['pid']})")
    for row in list_runs(runs_dir, status="running"):
        if (row.get("tags") or {}).get("sweep") == state.id and _pid_alive(row.get("pid"), row.get("host")):
            raise DctError(f"run {row['id']} of sweep {state.id} is still running (pid {row['pid']}); "
                           "wait for it to stop")


def run_sweep(
    state: SweepState, runs_dir: str | Path, *, jobs: int | None = None, ray_address: str | None = None,
    display: SweepDisplay | None = None, command: str | None = None, threads: int = 1,
) -> SweepState:
    """Run every cell of the sweep that is not done yet (a fresh sweep, or a resumed one).

    Locally (ray_address None): at most `jobs` (default: cores) spawned processes at once. With
    ray_address ("auto", an address, or "local" to start a Ray instance here with `jobs` CPUs): one Ray
    task per job, at most `jobs` (default: the cluster's CPUs) at once, writing into the same runs_dir
    (a path every node sees). SIGINT/SIGTERM stop the sweep: running cells finish as interrupted and the
    sweep's status says so; `run_sweep` again (dct sweep --resume) runs what is left. `threads`: torch
    and BLAS threads per cell; the nets are small, and a cell with more threads than it has free cores
    stalls in spin-waits (a DCT-MARL cell next to a busy core: 43 env steps/s at 2 threads, ~380 at 1).
    """
    runs_dir = Path(runs_dir)
    _check_not_running(state, runs_dir)
    reconcile(state, runs_dir)
    if command:
        state.data["commands"].append(command)
    backend = _LocalBackend() if ray_address is None else _RayBackend(ray_address, jobs)
    scheduler = None
    try:
        limit = max(1, int(jobs or (backend.cpus() if ray_address else os.cpu_count() or 1)))
        scheduler = _Scheduler(state, runs_dir, backend, limit, display or NullDisplay(), threads)
        state.data.update(status="running", pid=os.getpid(), host=socket.gethostname(),
                          backend="local" if ray_address is None else f"ray:{ray_address}", jobs=limit)
        state.save()

        def on_signal(signum, frame):
            scheduler.stop = True  # the loop notices within one poll and stops the running cells

        in_main = threading.current_thread() is threading.main_thread()
        previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
        try:
            try:
                scheduler.loop()
            except KeyboardInterrupt:
                scheduler.stop = True
            if scheduler.stop:
                scheduler.shutdown()
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
    finally:
        backend.close()
    counts = state.counts()
    if scheduler is not None and scheduler.stop:
        state.data["status"] = "interrupted"
    elif counts.get("done", 0) == len(state.cells):
        state.data["status"] = "done"
    elif counts.get("failed"):
        state.data["status"] = "failed"
    else:
        state.data["status"] = "interrupted"
    state.save()
    return state
