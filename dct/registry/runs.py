"""Run folders: atomic creation, run.json status and heartbeat, listing and lookup."""

from __future__ import annotations

import datetime as dt
import os
import re
from pathlib import Path
from typing import Any, Literal

import orjson

from dct.core.errors import DctError, RunCorrupt
from dct.core.run_states import RUN_KINDS, RUN_STATUSES
from dct.core.safeload import MAX_JSON_BYTES, load_json
from dct.registry.atomic import write_json_atomic
from dct.registry.clock import iso, now_utc, parse_iso
from dct.registry.ids import create_entry_dir, is_plain_name, new_id, not_a_folder
from dct.registry.liveness import RunLock, acquire_run_lock, lock_state, pid_alive, this_process
from dct.registry.lookup import find_entry
from dct.registry.provenance import git_state, package_versions

RunKind = Literal["train", "eval"]  # RUN_KINDS as a type (tests/test_fast_face.py holds the two equal)
STATUSES = RUN_STATUSES
HEARTBEAT_S = 10.0  # how often a writing loop refreshes run.json's heartbeat
STALE_AFTER_S = 60.0  # another host's "running" run whose heartbeat is older is "stale"
RUN_JSON = "run.json"
# run.json fields `dct runs` relies on, and the types they must have (anything else: the run is "corrupt")
_FIELD_TYPES: dict[str, tuple[type, ...]] = {
    "id": (str,), "kind": (str,), "status": (str,), "created": (str,), "heartbeat": (str,),
    "pid": (int, type(None)), "host": (str, type(None)), "seed": (int,), "recipe": (str,),
    "method": (str, type(None)),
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
        # the log reader (mcap, numpy) loads with the first run that needs its logs, not with the registry
        from dct.record.reader import log_segments

        return log_segments(self.dir)

    def next_log_path(self) -> Path:
        """Where the next segment goes: log.mcap for a new run, log-001.mcap, log-002.mcap ... on resume."""
        from dct.record.reader import segment_number

        numbers = [segment_number(p) for p in self.log_segments()]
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
    method: str | None = None,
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
        "method": method,
        "settings": recipe_settings(resolved_text),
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
    if run_dir.is_symlink():  # a run folder that is no link lies where it is listed: inside the registry
        return None, "the run folder is a link that leaves the registry"
    try:
        raw = (run_dir / RUN_JSON).read_bytes()
    except FileNotFoundError:
        return None, f"no {RUN_JSON}"
    except OSError as exc:
        return None, f"{RUN_JSON} cannot be read: {exc.strerror}"
    try:
        info = load_json(raw, RUN_JSON, ValueError)
    except ValueError as exc:
        return None, str(exc)
    if not isinstance(info, dict):
        return None, f"{RUN_JSON} is not a JSON object"
    if info.get("id") != run_dir.name:
        return None, f"{RUN_JSON} names another id ({str(info.get('id'))[:80]!r})"
    for key, types in _FIELD_TYPES.items():
        if key in info and (not isinstance(info[key], types) or isinstance(info[key], bool)):
            return None, f"{RUN_JSON} field {key!r} has a wrong type ({type(info[key]).__name__})"
    if info.get("status") not in STATUSES or info.get("kind") not in RUN_KINDS:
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
        raw = load_json((run_dir / RUN_JSON).read_bytes(), RUN_JSON, ValueError)
    except (OSError, ValueError):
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
        not_a_folder(runs_dir)
        return []  # no registry yet: no runs
    try:  # scandir: the entry's type comes with the listing (no stat per folder)
        with os.scandir(runs_dir) as entries:
            return [runs_dir / e.name for e in entries if not e.name.startswith(".") and e.is_dir()]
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


_STORED_METHOD = re.compile(r"^algo:\n  name: ([A-Za-z0-9_.-]+)$", re.M)


def run_method(run_dir: Path, info: dict) -> str | None:
    """The run's method (algo.name): run.json's, or for a run recorded before run.json kept it, read off
    its resolved.yaml (written by recipe_to_yaml: `algo:` then `  name: NAME`) without parsing the YAML."""
    if info.get("method"):
        return info["method"]
    try:
        found = _STORED_METHOD.search((Path(run_dir) / "resolved.yaml").read_text(encoding="utf-8", errors="replace"))
    except OSError:
        return None
    return found.group(1) if found else None


def _section_field(text: str, section: str, key: str) -> str | None:
    """`key`'s value in the top-level `section` of a resolved.yaml (recipe_to_yaml's block layout: a section
    line, then its fields indented by two spaces), None when absent; read without parsing the YAML (string
    search, not a regex: the listing does this for every run)."""
    head = f"{section}:\n"
    at = 0 if text.startswith(head) else text.find("\n" + head) + 1
    if at == 0 and not text.startswith(head):
        return None
    at += len(head)
    needle = f"  {key}: "
    while at < len(text) and text[at] in " #":
        end = text.find("\n", at)
        end = len(text) if end < 0 else end
        if text.startswith(needle, at):
            return text[at + len(needle):end].split("#", 1)[0].strip() or None
        at = end + 1
    return None


def recipe_settings(resolved_text: str) -> dict[str, Any]:
    """What a run's label says of its recipe (run.json `settings`, written at creation): `channel`
    (channel.model) and `train_steps` (train.total_steps), None where the text holds none."""
    total = _section_field(resolved_text, "train", "total_steps")
    return {"channel": _section_field(resolved_text, "channel", "model"),
            "train_steps": int(total) if total and total.isdigit() else None}


def run_settings(run_dir: Path, info: dict) -> dict[str, Any]:
    """The settings that tell runs of one method apart, for their labels: `channel`, `train_steps` (the
    checkpoint's env step for an eval of a trained policy, else train.total_steps) and the root `seed`.
    From run.json `settings`; a run made before run.json kept them has them read off its resolved.yaml."""
    settings = info.get("settings")
    if not isinstance(settings, dict):
        try:
            text = (Path(run_dir) / "resolved.yaml").read_text(encoding="utf-8", errors="replace")
        except OSError:
            text = ""
        settings = recipe_settings(text)
    steps = info.get("checkpoint")
    return {"channel": settings.get("channel"), "train_steps": settings.get("train_steps") if steps is None else steps,
            "seed": info.get("seed")}


def run_damage(run_dir: Path, info: dict, names: set[str]) -> str | None:
    """Why a finished run cannot be analysed as whole, or None: a done run's log that never finished or
    is gone, a done eval run's metrics.json missing, not JSON or not a metrics record. `names`: the files
    of the run folder."""
    if info.get("status") != "done":
        return None
    finished = [n for n in names if n.endswith(".mcap") and n.startswith("log")]
    partial = [n for n in names if n.endswith(".mcap.partial") and n.startswith("log")]
    if not finished and partial:
        return f"its log never finished (only {sorted(partial)[0]})"
    has_metrics = "metrics.json" in names
    if not finished and has_metrics:  # metrics are derived from the log: they had one
        return "its log is missing (metrics.json without log.mcap)"
    if info.get("kind") == "eval" and finished and not has_metrics:
        return "metrics.json is missing"
    if has_metrics:
        try:  # orjson alone (no depth count): the listing only looks at the top level, and it is 2,000 of them
            raw = (Path(run_dir) / "metrics.json").read_bytes()
            metrics = orjson.loads(raw) if len(raw) <= MAX_JSON_BYTES else None
        except OSError as exc:
            return f"metrics.json cannot be read: {exc.strerror}"
        except orjson.JSONDecodeError as exc:
            return f"metrics.json is not JSON ({exc.msg} at byte {exc.pos}; truncated?)"
        if not isinstance(metrics, dict) or not isinstance(metrics.get("metrics"), dict):
            return "metrics.json is not a metrics record (no `metrics` mapping)"
        for key in ("episodes", "collided_episodes"):
            if key in metrics and (isinstance(metrics[key], bool) or not isinstance(metrics[key], int)):
                return f"metrics.json field {key!r} has a wrong type ({type(metrics[key]).__name__})"
    return None


def run_method_names(run_dir: Path, info: dict) -> set[str]:
    """The names a run's method goes by: its name (run_method), and for an eval run the name and import
    path of the code that ran (run.json `code`, dct.registry.provenance.code_provenance)."""
    names = {run_method(run_dir, info)} - {None}
    code = info.get("code")
    if isinstance(code, dict):
        names |= {str(code[k]) for k in ("name", "import_path") if code.get(k)}
    return names


def list_runs(
    runs_dir: Path, status: str | None = None, kind: str | None = None, recipe: str | None = None,
    method: str | None = None,
) -> list[dict]:
    """run.json of every run, newest first, with `status` as effective_status shows it (a dead
    "running" run is "stale"; run.json itself is not rewritten), `method` and `settings` (run_settings). A run whose run.json is
    damaged is a row with status "corrupt", a finished run whose log or metrics are damaged one with
    status "damaged", each with `error` saying why; neither hides the others. Filters match exactly;
    `method` matches a method's name or the import path of its code (run_method_names)."""
    now = now_utc()
    rows = []
    runs_dir = Path(runs_dir)
    for run_dir in _run_dirs(runs_dir):
        info, problem = info_problem(run_dir)
        if info is None:
            if not (run_dir / RUN_JSON).exists() and not run_dir.is_symlink():
                continue  # not a run folder (a stray folder in the registry)
            row = _corrupt_row(run_dir, problem)
        else:
            if kind is not None and info.get("kind") != kind or recipe is not None and info.get("recipe") != recipe:
                continue
            run_meth = run_method(run_dir, info)
            # only a "running" run needs its lock probed (a done one is done whoever holds what)
            locked = lock_state(run_dir) if info.get("status") == "running" else None
            row = {**info, "status": effective_status(info, now, locked), "method": run_meth,
                   "settings": run_settings(run_dir, info)}
            try:
                names = set(os.listdir(run_dir))
            except OSError as exc:
                names, damage = set(), f"the run folder cannot be listed: {exc.strerror}"
            else:
                damage = run_damage(run_dir, info, names)
            if damage:
                row.update(status="damaged", error=damage)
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
