"""The driver side of runs that come home: what a job takes with it (parent and resumed runs, user CSVs)
and where shipped runs land (a staging copy under the sweep folder, moved into the registry whole)."""

from __future__ import annotations

import shutil
from pathlib import Path

from dct.registry import is_plain_name
from dct.sweep.node import PROFILE_LISTS
from dct.sweep.shipping import ShipError, apply_ops, folder_ops, promote

STORAGES = ("auto", "ship", "shared")
INCOMING = "incoming"  # runs/sweeps/<id>/incoming/<run id>: the last shipped state of an unfinished run
POLICIES = ".policies"  # incoming/.policies/<run id>: a training run cut down to what an evaluation loads
RUN_FILES = ("run.json", "recipe.yaml", "resolved.yaml")


def storage_mode(ray_address: str | None, storage: str = "auto") -> str:
    """local (no Ray), shared (every node sees the runs dir at its path) or ship (runs come home)."""
    if ray_address is None:
        return "local"
    if storage == "auto":
        return "shared" if ray_address == "local" else "ship"
    return storage


def describe_storage(mode: str, runs_dir: Path) -> str:
    """The line `dct sweep` prints at start: where the cells' runs are written."""
    return {
        "local": f"runs: written by local processes into {runs_dir}",
        "shared": f"runs: every Ray node writes directly into {runs_dir} (a path all nodes must mount)",
        "ship": f"runs: each Ray node writes its cells locally and ships each run home into {runs_dir}",
    }[mode]


def _user_files(recipe: dict) -> dict[str, bytes]:
    """The CSV files a recipe names by path (bundled profile names stay names)."""
    from dct.data.leaders import bundled_profiles

    bundled = set(bundled_profiles())
    files = {}
    for section, field in PROFILE_LISTS:
        for ref in (recipe.get(section) or {}).get(field) or []:
            if isinstance(ref, str) and ref not in bundled and Path(ref).is_file():
                files[ref] = Path(ref).read_bytes()
    return files


def _policy_files(job: dict) -> dict[str, dict[str, bytes]]:
    """The files of the shipped policy a job evaluates or continues (`--trained-from policies`), by the
    job field that names it: a node may have another checkout's package, or none of the driver's folders."""
    from dct.policies.bundle import CURVE_FILE, META_FILE, RECIPE_FILE, STATE_FILE, WEIGHTS_FILE

    out = {}
    for field, names in (("policy", (WEIGHTS_FILE, META_FILE, RECIPE_FILE)),
                         ("start_from", (WEIGHTS_FILE, META_FILE, RECIPE_FILE, CURVE_FILE, STATE_FILE))):  # fmt: skip
        folder = (job.get(field) or {}).get("folder")
        if folder and Path(folder).is_dir():
            out[field] = {n: (Path(folder) / n).read_bytes() for n in names if (Path(folder) / n).is_file()}
    return out


class RunsHome:
    """Packs a Ray job's inputs (user files; with `ship` also the runs it reads) and receives its
    shipped run."""

    def __init__(self, sweep_dir: Path, runs_dir: Path, ship: bool = True):
        self.incoming = Path(sweep_dir) / INCOMING
        self.runs_dir = Path(runs_dir)
        self.ship = ship

    def staging(self, run_id: str) -> Path:
        if not is_plain_name(run_id):
            raise ShipError(f"not a run id: {run_id!r}")
        return self.incoming / run_id

    def _run_folder(self, run_id: str) -> Path | None:
        """A run as the driver last saw it: its staging copy (newer: an attempt shipped to it since)
        or its registry folder."""
        for folder in (self.staging(run_id), self.runs_dir / run_id):
            if (folder / "run.json").is_file():
                return folder
        return None

    def _policy_copy(self, run_id: str) -> Path | None:
        """The training run an evaluation loads its policy from, cut down to its record files and a log
        holding only its latest checkpoint (the full log of a 1M-step run is gigabytes; each evaluation
        cell would carry it). Built once per run."""
        from dct.loops.train import checkpoint_name, load_checkpoint
        from dct.record.reader import read_run_logs
        from dct.record.writer import McapRecorder
        from dct.registry import find_run

        copy = self.incoming / POLICIES / run_id
        if (copy / "run.json").is_file():
            return copy
        source = self.runs_dir / run_id
        if not (source / "run.json").is_file():
            return None
        step, _ = load_checkpoint(find_run(self.runs_dir, run_id))
        name = checkpoint_name(step)
        data = read_run_logs(source, topics=()).attachments[name]
        tmp = self.incoming / POLICIES / f".{run_id}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        for file in RUN_FILES:
            if (source / file).is_file():
                shutil.copy2(source / file, tmp / file)
        McapRecorder(tmp / "log.mcap", {"source": str(source / "log.mcap")}, {name: data}).close()
        tmp.rename(copy)
        return copy

    def payload(self, job: dict) -> dict:
        """The job as it travels: with its inputs. A run to resume is also laid out as its staging copy,
        so the operations the node ships next apply to exactly what it started from."""
        files = _user_files(job["recipe"])
        policies = _policy_files(job)
        if not self.ship:  # shared storage: every node reads the runs where they are
            return {**job, "inputs": {"runs": {}, "files": files, "policies": policies}}
        runs: dict[str, list] = {}
        if job.get("train_run"):
            folder = self._policy_copy(job["train_run"])
            if folder is not None:
                runs[job["train_run"]] = folder_ops(folder)
        run_id = job.get("resume_run")
        folder = self._run_folder(run_id) if run_id else None
        if folder is not None:
            if folder != self.staging(run_id):
                shutil.rmtree(self.staging(run_id), ignore_errors=True)
                shutil.copytree(folder, self.staging(run_id))
            runs[run_id] = folder_ops(folder)
        return {**job, "inputs": {"runs": runs, "files": files, "policies": policies}}

    def receive(self, run_id: str, ops: list, final: bool) -> Path | None:
        """Apply shipped operations; on the final one move the run into the registry (returns it)."""
        staging = self.staging(run_id)
        apply_ops(staging, ops)
        if not final:
            return None
        return promote(staging, self.runs_dir, run_id)

    def clear(self) -> None:
        """Forget staged copies (the sweep is done: nothing will resume from them)."""
        shutil.rmtree(self.incoming, ignore_errors=True)
