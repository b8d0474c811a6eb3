"""The runs/ folder: run ids, atomic creation, run.json status and heartbeat, listing and prefix lookup."""

from __future__ import annotations

import datetime as dt
import json
import os
import re
import secrets
import socket
import subprocess
import sys
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any, Literal

from dct.errors import AmbiguousRunId, DctError, RunNotFound
from dct.record.reader import log_segments, segment_number

RunKind = Literal["train", "eval"]
STATUSES = ("running", "done", "failed", "interrupted")
STALE_AFTER_S = 60.0  # a "running" run whose process is gone and whose heartbeat is older is "stale"
_ID_CHARS = re.compile(r"^[A-Za-z0-9._-]+$")
_PACKAGES = ("dct", "numpy", "torch", "pydantic", "mcap", "orjson", "libsumo", "eclipse-sumo", "pettingzoo")
_MAX_CANDIDATES = 10


def default_runs_dir() -> Path:
    """$DCT_RUNS_DIR if set, else ./runs."""
    return Path(os.environ.get("DCT_RUNS_DIR") or "runs")


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _iso(t: dt.datetime) -> str:
    return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _parse_iso(text: str) -> dt.datetime:
    return dt.datetime.fromisoformat(text.replace("Z", "+00:00"))


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)


def git_state() -> dict[str, Any]:
    """Commit and dirty flag of the checkout dct is imported from; nulls when it is not a git checkout
    (an installed wheel) or git is missing."""
    src = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=src, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        porcelain = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=src,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit or None, "dirty": bool(porcelain.strip())}


def package_versions() -> dict[str, str | None]:
    """Python and the versions of the packages a run's results depend on (None: not installed)."""
    versions: dict[str, str | None] = {"python": sys.version.split()[0]}
    for name in _PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def _pid_alive(info: dict) -> bool:
    """Whether the process that wrote run.json still runs (False when it ran on another host)."""
    pid = info.get("pid")
    if not pid or info.get("host") != socket.gethostname():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    except OSError:
        return False
    return True


def effective_status(info: dict, now: dt.datetime | None = None) -> str:
    """The status to show: run.json's, except "stale" for a "running" run whose process is gone
    and whose heartbeat is older than STALE_AFTER_S (it was killed without a chance to say so)."""
    status = info.get("status", "failed")
    if status != "running" or _pid_alive(info):
        return status
    try:
        age_s = ((now or _now()) - _parse_iso(info["heartbeat"])).total_seconds()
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
        _write_json_atomic(self.dir / "run.json", self.info)

    def heartbeat(self) -> None:
        self.update(heartbeat=_iso(_now()))

    def finish(self, status: str) -> None:
        """Record how the run ended: done, failed or interrupted."""
        if status not in STATUSES or status == "running":
            raise DctError(f"a run finishes as done, failed or interrupted, not {status!r}")
        now = _iso(_now())
        self.update(status=status, ended=now, heartbeat=now)

    def __repr__(self) -> str:
        return f"Run({self.id!r}, status={self.status!r})"


def _new_id(created: dt.datetime, recipe_name: str, seed: int) -> str:
    return f"{created:%Y%m%d-%H%M%S}-{recipe_name}-s{seed}-{secrets.token_hex(3)}"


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
    if not _ID_CHARS.match(recipe_name) or recipe_name.startswith("."):
        raise DctError(f"recipe name {recipe_name!r} cannot be part of a run id (letters, digits, . _ -)")
    runs_dir = Path(runs_dir)
    runs_dir.mkdir(parents=True, exist_ok=True)
    created = _now()
    info: dict[str, Any] = {
        "id": None,
        "kind": kind,
        "parent": parent,
        "status": "running",
        "heartbeat": _iso(created),
        "created": _iso(created),
        "ended": None,
        "recipe": recipe_name,
        "seed": seed,
        "tags": dict(tags or {}),
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "git": git_state(),
        "versions": package_versions(),
    }
    tmp = runs_dir / f".tmp-{secrets.token_hex(8)}"
    tmp.mkdir()
    try:
        (tmp / "recipe.yaml").write_text(recipe_text)
        (tmp / "resolved.yaml").write_text(resolved_text)
        for _ in range(100):
            info["id"] = _new_id(created, recipe_name, seed)
            _write_json_atomic(tmp / "run.json", info)
            try:
                # rename onto an existing (non-empty) folder fails, so an id is never shared
                os.rename(tmp, runs_dir / info["id"])
            except OSError:
                if (runs_dir / info["id"]).exists():
                    continue
                raise
            return Run(runs_dir / info["id"], info)
        raise DctError(f"could not find a free run id in {runs_dir}")
    finally:
        if tmp.exists():
            for p in tmp.iterdir():
                p.unlink()
            tmp.rmdir()


def _read_info(run_dir: Path) -> dict | None:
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
    runs_dir = Path(runs_dir)
    key = id_or_prefix.strip()
    if not key or key.startswith(".") or not _ID_CHARS.match(key):
        raise RunNotFound(f"not a run id: {id_or_prefix!r}")
    exact = runs_dir / key
    if exact.is_dir() and (info := _read_info(exact)) is not None:
        return Run(exact, info)
    matches = sorted(p.name for p in _run_dirs(runs_dir) if p.name.startswith(key) and _read_info(p))
    if not matches:
        raise RunNotFound(f"no run matches {key!r} in {runs_dir}/")
    if len(matches) > 1:
        shown = matches[:_MAX_CANDIDATES]
        more = f" and {len(matches) - len(shown)} more" if len(matches) > len(shown) else ""
        raise AmbiguousRunId(f"{key!r} matches {len(matches)} runs: {', '.join(shown)}{more}")
    return Run(runs_dir / matches[0], _read_info(runs_dir / matches[0]))  # type: ignore[arg-type]


def list_runs(
    runs_dir: Path, status: str | None = None, kind: str | None = None, recipe: str | None = None
) -> list[dict]:
    """run.json of every run, newest first, with `status` as effective_status shows it (a dead
    "running" run is "stale"; run.json itself is not rewritten). Filters match exactly."""
    now = _now()
    rows = []
    for run_dir in _run_dirs(runs_dir):
        info = _read_info(run_dir)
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
