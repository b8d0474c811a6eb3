"""Run folders: atomic creation, run.json status and heartbeat, listing and lookup."""

from __future__ import annotations

import datetime as dt
import json
import os
from pathlib import Path
from typing import Any, Literal

import yaml

from dct.errors import DctError, RunCorrupt
from dct.record.reader import log_segments, segment_number
from dct.registry.atomic import write_json_atomic
from dct.registry.clock import iso, now_utc, parse_iso
from dct.registry.ids import create_entry_dir, is_plain_name, new_id
from dct.registry.liveness import RunLock, acquire_run_lock, lock_state, pid_alive, this_process
from dct.registry.lookup import find_entry
from dct.registry.provenance import git_state, package_versions

RunKind = Literal["train", "eval"]
STATUSES = ("running", "done", "failed", "interrupted")
HEARTBEAT_S = 10.0  # how often a writing loop refreshes run.json's heartbeat
STALE_AFTER_S = 60.0  # another host's "running" run whose heartbeat is older is "stale"
RUN_JSON = "run.json"
# run.json fields `dct runs` relies on, and the types they must have (anything else: the run is "corrupt")
_FIELD_TYPES: dict[str, tuple[type, ...]] = {
    "id": (str,), "kind": (str,), "status": (str,), "created": (str,), "heartbeat": (str,),
    "pid": (int, type(None)), "host": (str, type(None)), "seed": (int,), "recipe": (str,),
}


def default_runs_dir() -> Path:
    """$DCT_RUNS_DIR if set (and not empty), else ./runs."""
    return Path(os.environ.get("DCT_RUNS_DIR") or "runs")


def effective_status(info: dict, now: dt.datetime | None = None, locked: bool | None = None) -> str:
    """The status to show: run.json's, except "stale" for a "running" run nobody writes any more (it
    was killed without a chance to say so). On this host the run's writer lock answers (`locked`, from
    lock_state): free means stale at once, even in a run's first seconds. A run of another host, or one
    without a lock file, is stale when its process is gone and its heartbeat is older than STALE_AFTER_S."""
    status = info.get("status", "failed")
    if status != "running":
        return status
    if locked is not None and info.get("host") == this_process()["host"]:
        return "running" if locked else "stale"
    if pid_alive(info.get("pid"), info.get("host")):
        return status
    try:
        age_s = ((now or now_utc()) - parse_iso(info["heartbeat"])).total_seconds()
    except (KeyError, TypeError, ValueError):
        return "stale"
    return "stale" if age_s > STALE_AFTER_S else status


class Run:
    """One run folder and its run.json."""

    def __init__(self, run_dir: Path, info: dict, lock: RunLock | None = None):
        self.dir = Path(run_dir)
        self.info = info
        self.lock = lock  # held while this process writes the run

    def claim(self, what: str = "run") -> None:
        """Become the run's one writer (resume): take its lock (RunLocked names the live writer) and
        re-read run.json under it. Nothing is written yet: start_writing() says so once the caller
        decided to go on; release() gives the run up unchanged."""
        if self.lock is None or not self.lock.held:
            self.lock = acquire_run_lock(self.dir, what)
        fresh = read_info(self.dir)
        if fresh is None:
            self.release()
            raise RunCorrupt(f"run {self.dir.name}: {RUN_JSON} cannot be read")
        self.info = fresh

    def start_writing(self, **fields: Any) -> None:
        """Record this process as the run's writer: pid, host, start time, a fresh heartbeat, running."""
        now = iso(now_utc())
        self.update(status="running", started=now, heartbeat=now, ended=None, **this_process(), **fields)

    def release(self) -> None:
        """Give up the writer lock (finish() does; so does the process's death)."""
        if self.lock is not None:
            self.lock.release()

    @property
    def id(self) -> str:
        return self.info["id"]

    @property
    def log_path(self) -> Path:
        return self.dir / "log.mcap"

    @property
    def status(self) -> str:
        return effective_status(self.info, locked=lock_state(self.dir))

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
        try:
            self.update(status=status, ended=now, heartbeat=now)
        finally:
            self.release()

    def __repr__(self) -> str:
        return f"Run({self.id!r}, status={self.status!r})"

    @property
    def locked(self) -> bool | None:
        return lock_state(self.dir)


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
    locked: bool = False,
) -> Run:
    """Create a run folder atomically: it is built as runs/.tmp-<hex> and renamed into place, so a
    run folder either holds run.json, recipe.yaml and resolved.yaml or does not exist. With `locked`
    the writer lock is taken inside the folder before it appears (no moment where it looks stale);
    finish() releases it."""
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
        "started": iso(created),
        "ended": None,
        "recipe": recipe_name,
        "seed": seed,
        "tags": dict(tags or {}),
        **this_process(),
        "git": git_state(),
        "versions": package_versions(),
    }

    held: list[RunLock] = []

    def fill(folder: Path, run_id: str) -> None:
        if not (folder / "recipe.yaml").exists():
            (folder / "recipe.yaml").write_text(recipe_text)
            (folder / "resolved.yaml").write_text(resolved_text)
            if locked:
                held.append(acquire_run_lock(folder))
        info["id"] = run_id
        write_json_atomic(folder / RUN_JSON, info)

    try:
        run_dir = create_entry_dir(Path(runs_dir), lambda: new_run_id(created, recipe_name, seed), fill, "run")
    except BaseException:
        for lock in held:
            lock.release()
        raise
    return Run(run_dir, info, held[0] if held else None)


def info_problem(run_dir: Path) -> tuple[dict | None, str | None]:
    """(run.json, None) of a sound run folder, else (None, what is wrong with it)."""
    run_dir = Path(run_dir)
    if run_dir.is_symlink() or Path(os.path.realpath(run_dir)).parent != Path(os.path.realpath(run_dir.parent)):
        return None, "the run folder is a link that leaves the registry"
    try:
        raw = (run_dir / RUN_JSON).read_bytes()
    except FileNotFoundError:
        return None, f"no {RUN_JSON}"
    except OSError as exc:
        return None, f"{RUN_JSON} cannot be read: {exc.strerror}"
    try:
        info = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        return None, f"{RUN_JSON} is not valid JSON ({exc.__class__.__name__})"
    if not isinstance(info, dict):
        return None, f"{RUN_JSON} is not a JSON object"
    if info.get("id") != run_dir.name:
        return None, f"{RUN_JSON} names another id ({str(info.get('id'))[:80]!r})"
    for key, types in _FIELD_TYPES.items():
        if key in info and (not isinstance(info[key], types) or isinstance(info[key], bool)):
            return None, f"{RUN_JSON} field {key!r} has a wrong type ({type(info[key]).__name__})"
    if info.get("status") not in STATUSES or info.get("kind") not in ("train", "eval"):
        return None, f"{RUN_JSON} has status {str(info.get('status'))[:40]!r} / kind {str(info.get('kind'))[:40]!r}"
    for key in ("created", "heartbeat"):
        try:
            parse_iso(info.get(key) or "")
        except ValueError:
            return None, f"{RUN_JSON} field {key!r} is not a time"
    return info, None


def _corrupt_row(run_dir: Path, problem: str | None) -> dict:
    """The listing's row of a damaged run: its id, status "corrupt", why, and the text fields that survived."""
    row: dict[str, Any] = {"id": run_dir.name, "kind": "?", "recipe": "?", "status": "corrupt", "error": problem}
    try:
        raw = json.loads((run_dir / RUN_JSON).read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return row
    if isinstance(raw, dict):
        for key in ("kind", "recipe", "created"):
            if isinstance(raw.get(key), str):
                row[key] = raw[key][:200]
    return row


def read_info(run_dir: Path) -> dict | None:
    """run.json of a run folder, or None when it is missing, unreadable, malformed or names another id."""
    return info_problem(run_dir)[0]


def _run_dirs(runs_dir: Path) -> list[Path]:
    if not runs_dir.is_dir():
        return []
    try:
        return [p for p in runs_dir.iterdir() if p.is_dir() and not p.name.startswith(".")]
    except OSError as exc:
        raise DctError(f"cannot list the registry {runs_dir}: {exc.strerror}") from None


def find_run(runs_dir: Path, id_or_prefix: str) -> Run:
    """The run with this id, or the only run whose id starts with it. Ids never leave runs_dir (a run
    folder that is a link out of it is refused); a damaged run.json is RunCorrupt, naming the damage."""
    run_dir = find_entry(Path(runs_dir), id_or_prefix, lambda p: (p / RUN_JSON).exists() or p.is_symlink(), "run")
    info, problem = info_problem(run_dir)
    if info is None:
        raise RunCorrupt(f"run {run_dir.name} is corrupt: {problem}")
    return Run(run_dir, info)


def run_method_names(run_dir: Path, info: dict) -> set[str]:
    """The names a run's method goes by: run.json's `method` name and import path (an eval run), else its
    resolved recipe's algo.name (a train run, or an eval run older than `method`)."""
    method = info.get("method")
    if isinstance(method, dict):
        return {str(method[k]) for k in ("name", "import_path") if method.get(k)}
    try:
        algo = (yaml.safe_load((run_dir / "resolved.yaml").read_text(encoding="utf-8")) or {}).get("algo") or {}
    except (OSError, ValueError, AttributeError, yaml.YAMLError):
        return set()
    return {str(algo["name"])} if isinstance(algo, dict) and algo.get("name") else set()


def list_runs(
    runs_dir: Path, status: str | None = None, kind: str | None = None, recipe: str | None = None,
    method: str | None = None,
) -> list[dict]:
    """run.json of every run, newest first, with `status` as effective_status shows it (a dead
    "running" run is "stale"; run.json itself is not rewritten). A run whose run.json is damaged is a
    row with status "corrupt" and `error` saying why; it never hides the others. Filters match exactly;
    `method` matches a method's name or import path (run_method_names)."""
    now = now_utc()
    rows = []
    for run_dir in _run_dirs(Path(runs_dir)):
        info, problem = info_problem(run_dir)
        if info is None:
            if not (run_dir / RUN_JSON).exists() and not run_dir.is_symlink():
                continue  # not a run folder (a stray folder in the registry)
            row = _corrupt_row(run_dir, problem)
        else:
            row = {**info, "status": effective_status(info, now, lock_state(run_dir))}
        if status is not None and row["status"] != status:
            continue
        if kind is not None and row.get("kind") != kind:
            continue
        if recipe is not None and row.get("recipe") != recipe:
            continue
        if method is not None and (info is None or method not in run_method_names(run_dir, info)):
            continue
        rows.append(row)
    rows.sort(key=lambda r: (r.get("created") or "", r["id"]), reverse=True)
    return rows
