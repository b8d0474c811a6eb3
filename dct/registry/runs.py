"""Run folders: atomic creation, run.json status and heartbeat, listing and lookup."""

from __future__ import annotations

import datetime as dt
import json
import os
from pathlib import Path
from typing import Any, Literal

from dct.errors import DctError, RunNotFound
from dct.record.reader import log_segments, segment_number
from dct.registry.atomic import write_json_atomic
from dct.registry.clock import iso, now_utc, parse_iso
from dct.registry.ids import create_entry_dir, is_plain_name, new_id
from dct.registry.liveness import pid_alive, this_process
from dct.registry.lookup import find_entry
from dct.registry.provenance import git_state, package_versions

RunKind = Literal["train", "eval"]
STATUSES = ("running", "done", "failed", "interrupted")
STALE_AFTER_S = 60.0  # a "running" run whose process is gone and whose heartbeat is older is "stale"


def default_runs_dir() -> Path:
    """$DCT_RUNS_DIR if set (and not empty), else ./runs."""
    return Path(os.environ.get("DCT_RUNS_DIR") or "runs")


def effective_status(info: dict, now: dt.datetime | None = None) -> str:
    """The status to show: run.json's, except "stale" for a "running" run whose process is gone
    and whose heartbeat is older than STALE_AFTER_S (it was killed without a chance to say so)."""
    status = info.get("status", "failed")
    if status != "running" or pid_alive(info.get("pid"), info.get("host")):
        return status
    try:
        age_s = ((now or now_utc()) - parse_iso(info["heartbeat"])).total_seconds()
    except (KeyError, TypeError, ValueError):
        return "stale"
    return "stale" if age_s > STALE_AFTER_S else status


class Run:
    """One run folder and its run.json."""

    def __init__(self, run_dir: Path, info: dict):
        self.dir = Path(run_dir)
        self.info = info

    @property
    def id(self) -> str:
        return self.info["id"]

    @property
    def log_path(self) -> Path:
        return self.dir / "log.mcap"

    @property
    def status(self) -> str:
        return effective_status(self.info)

    def log_segments(self) -> list[Path]:
        """log.mcap, log-001.mcap, ... (finished or .partial) in order."""
        return log_segments(self.dir)

    def next_log_path(self) -> Path:
        """Where the next segment goes: log.mcap for a new run, log-001.mcap, log-002.mcap ... on resume."""
        numbers = [segment_number(p) for p in log_segments(self.dir)]
        if not numbers:
            return self.log_path
        return self.dir / f"log-{max(numbers) + 1:03d}.mcap"

    def update(self, **fields: Any) -> None:
        """Set fields of run.json and rewrite it atomically (readers never see half a file)."""
        self.info.update(fields)
        write_json_atomic(self.dir / "run.json", self.info)

    def heartbeat(self) -> None:
        self.update(heartbeat=iso(now_utc()))

    def finish(self, status: str) -> None:
        """Record how the run ended: done, failed or interrupted."""
        if status not in STATUSES or status == "running":
            raise DctError(f"a run finishes as done, failed or interrupted, not {status!r}")
        now = iso(now_utc())
        self.update(status=status, ended=now, heartbeat=now)

    def __repr__(self) -> str:
        return f"Run({self.id!r}, status={self.status!r})"


def new_run_id(created: dt.datetime, recipe_name: str, seed: int) -> str:
    """`<yyyymmdd-hhmmss>-<recipe>-s<seed>-<6 hex>`."""
    return new_id(created, recipe_name, f"s{seed}")


def create_run(
    runs_dir: Path,
    recipe_name: str,
    seed: int,
    kind: RunKind,
    recipe_text: str,
    resolved_text: str,
    parent: str | None = None,
    tags: dict | None = None,
) -> Run:
    """Create a run folder atomically: it is built as runs/.tmp-<hex> and renamed into place, so a
    run folder either holds run.json, recipe.yaml and resolved.yaml or does not exist."""
    if kind not in ("train", "eval"):
        raise DctError(f"a run is 'train' or 'eval', not {kind!r}")
    if not is_plain_name(recipe_name):
        raise DctError(f"recipe name {recipe_name!r} cannot be part of a run id (letters, digits, . _ -)")
    created = now_utc()
    info: dict[str, Any] = {
        "id": None,
        "kind": kind,
        "parent": parent,
        "status": "running",
        "heartbeat": iso(created),
        "created": iso(created),
        "ended": None,
        "recipe": recipe_name,
        "seed": seed,
        "tags": dict(tags or {}),
        **this_process(),
        "git": git_state(),
        "versions": package_versions(),
    }

    def fill(folder: Path, run_id: str) -> None:
        if not (folder / "recipe.yaml").exists():
            (folder / "recipe.yaml").write_text(recipe_text)
            (folder / "resolved.yaml").write_text(resolved_text)
        info["id"] = run_id
        write_json_atomic(folder / "run.json", info)

    run_dir = create_entry_dir(Path(runs_dir), lambda: new_run_id(created, recipe_name, seed), fill, "run")
    return Run(run_dir, info)


def read_info(run_dir: Path) -> dict | None:
    """run.json of a run folder, or None when it is missing, unreadable or names another id."""
    try:
        info = json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) and info.get("id") == run_dir.name else None


def _run_dirs(runs_dir: Path) -> list[Path]:
    if not runs_dir.is_dir():
        return []
    return [p for p in runs_dir.iterdir() if p.is_dir() and not p.name.startswith(".")]


def find_run(runs_dir: Path, id_or_prefix: str) -> Run:
    """The run with this id, or the only run whose id starts with it. Ids never leave runs_dir."""
    run_dir = find_entry(Path(runs_dir), id_or_prefix, lambda p: read_info(p) is not None, "run")
    info = read_info(run_dir)
    if info is None:  # removed or damaged between the lookup and now
        raise RunNotFound(f"run {run_dir.name}: run.json cannot be read")
    return Run(run_dir, info)


def list_runs(
    runs_dir: Path, status: str | None = None, kind: str | None = None, recipe: str | None = None
) -> list[dict]:
    """run.json of every run, newest first, with `status` as effective_status shows it (a dead
    "running" run is "stale"; run.json itself is not rewritten). Filters match exactly."""
    now = now_utc()
    rows = []
    for run_dir in _run_dirs(Path(runs_dir)):
        info = read_info(run_dir)
        if info is None:
            continue
        row = {**info, "status": effective_status(info, now)}
        if status is not None and row["status"] != status:
            continue
        if kind is not None and row.get("kind") != kind:
            continue
        if recipe is not None and row.get("recipe") != recipe:
            continue
        rows.append(row)
    rows.sort(key=lambda r: (r.get("created") or "", r["id"]), reverse=True)
    return rows
