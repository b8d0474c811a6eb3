"""The node side of where a cell's run lives: the driver's runs dir itself (local processes, or shared
storage every node mounts at that path), or a scratch registry on the node whose run is shipped home.
Inputs are unpacked on the node first: user leader CSVs and the shipped policy a cell evaluates or
continues (any Ray cell), parent training runs and the run to resume (shipping only)."""

from __future__ import annotations

import os
import shutil
import socket
import sys
import tempfile
from pathlib import Path

from dct.core.errors import DctError
from dct.sweep.shipping import SMALL_BYTES, FolderSync, apply_ops

SCRATCH_ENV = "DCT_NODE_SCRATCH"  # where a node keeps a cell's run until it is home (default: the temp dir)
PROFILE_LISTS = (("leader", "profiles"), ("eval", "profiles"))  # recipe fields that may name user CSVs


def node_label() -> str:
    """host:ray-node-id (short) inside a Ray task, else the host name."""
    ray = sys.modules.get("ray")  # a Ray worker has it imported; a local cell need not pay for it
    if ray is not None and ray.is_initialized():
        return f"{socket.gethostname()}:{ray.get_runtime_context().get_node_id()[:6]}"
    return socket.gethostname()


def _batches(ops: list[tuple]) -> list[list[tuple]]:
    """Operations grouped so that one queue item carries a few MiB at most."""
    out: list[list[tuple]] = [[]]
    size = 0
    for op in ops:
        n = len(op[-1]) if isinstance(op[-1], bytes) else 0
        if out[-1] and size + n > SMALL_BYTES * 4:
            out.append([])
            size = 0
        out[-1].append(op)
        size += n
    return out


class NodeHome:
    """Sets up a job's registry on this node; for shipping, `sync()` sends what changed in its run
    folders to the driver and `finish()` sends the rest with the final mark."""

    def __init__(self, job: dict, events, token: str):
        self.events, self.token, self.node = events, token, node_label()
        self.storage = job.get("storage", "local")
        self.scratch: Path | None = None
        self.inputs_only: set[str] = set()
        self.syncs: dict[str, FolderSync] = {}
        if self.storage == "shared" and not (Path(job["sweep_dir"]) / "sweep.json").is_file():
            raise DctError(f"shared storage: {job['sweep_dir']} is not visible on node {self.node} "
                           "(mount the runs dir at the same path on every node, or drop --ray-storage shared)")
        self.job = job if self.storage == "local" else self._unpack(job)

    def _unpack(self, job: dict) -> dict:
        """Inputs onto this node's scratch folder: user files (both Ray modes), runs (ship only)."""
        base = Path(os.environ.get(SCRATCH_ENV) or tempfile.gettempdir())
        base.mkdir(parents=True, exist_ok=True)
        self.scratch = Path(tempfile.mkdtemp(prefix="dct-cell-", dir=base))
        inputs = job.get("inputs") or {}
        recipe = _with_local_files(job["recipe"], inputs.get("files") or {}, self.scratch / "inputs")
        job = {**job, **_with_local_policies(job, inputs.get("policies") or {}, self.scratch / "policies")}
        if self.storage != "ship":
            return {**job, "recipe": recipe, "inputs": None}
        runs = self.scratch / "runs"
        for run_id, ops in (inputs.get("runs") or {}).items():
            apply_ops(runs / run_id, ops)
            if run_id == job.get("resume_run"):
                self.syncs[run_id] = FolderSync(runs / run_id)
                self.syncs[run_id].prime()  # the driver's staging copy holds exactly this
            else:
                self.inputs_only.add(run_id)
        runs.mkdir(parents=True, exist_ok=True)
        # this copy of the runs goes with the scratch folder, so a stopped training keeps no buffer here
        return {**job, "runs_dir": str(runs), "recipe": recipe, "inputs": None, "buffer_on_stop": False}

    def _send(self, final: bool) -> None:
        runs = self.scratch / "runs"
        for folder in sorted(p for p in runs.iterdir() if p.is_dir() and not p.name.startswith(".")):
            if folder.name in self.inputs_only:
                continue
            sync = self.syncs.setdefault(folder.name, FolderSync(folder))
            batches = _batches(sync.changes())
            for i, batch in enumerate(batches):
                last = final and i == len(batches) - 1
                if batch or last:
                    self.events.put(("ship", self.token, folder.name, batch, last))

    def sync(self) -> None:
        if self.storage == "ship":
            self._send(final=False)

    def finish(self) -> None:
        if self.scratch is None:
            return
        try:
            if self.storage == "ship":
                self._send(final=True)
        finally:
            shutil.rmtree(self.scratch, ignore_errors=True)


def _with_local_policies(job: dict, shipped: dict[str, dict[str, bytes]], folder: Path) -> dict:
    """The job's policy fields pointing at this node's copies of the policy folders that came with it."""
    out = {}
    for field, files in shipped.items():
        ref = dict(job[field])
        target = folder / field / ref["name"]
        target.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            (target / name).write_bytes(data)
        out[field] = {**ref, "folder": str(target), "driver_folder": ref["folder"]}
    return out


def _with_local_files(recipe: dict, files: dict[str, bytes], folder: Path) -> dict:
    """The recipe with every shipped CSV reference pointing at its copy on this node."""
    if not files:
        return recipe
    folder.mkdir(parents=True, exist_ok=True)
    local = {}
    for i, (ref, data) in enumerate(sorted(files.items())):
        path = folder / f"{i:03d}" / Path(ref).name  # the file's own name: profiles are named after it
        path.parent.mkdir()
        path.write_bytes(data)
        local[ref] = str(path)
    out = {**recipe}
    for section, field in PROFILE_LISTS:
        if isinstance(out.get(section), dict) and isinstance(out[section].get(field), list):
            out[section] = {**out[section], field: [local.get(r, r) for r in out[section][field]]}
    return out
