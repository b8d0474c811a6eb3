"""sweep.json against the registry: what finished counts (even if sweep.json missed it), and another
sweep's finished training is reused for the same experiment."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from dct.errors import RunNotFound
from dct.registry import find_run, list_runs
from dct.sweep.cells import comparable_recipe

if TYPE_CHECKING:
    from dct.sweep.store import SweepState


def _training_key(state: SweepState, group: str) -> str:
    key = next(c["key"] for c in state.cells if c["group"] == group)
    return json.dumps(comparable_recipe(state.recipes(key)[0]), sort_keys=True)


def link_training(state: SweepState, source: SweepState, runs_dir: str | Path) -> int:
    """Point learning groups of `state` at `source`'s finished training runs of the same experiment;
    returns how many were linked."""
    finished: dict[str, str] = {}
    for group, info in source.groups.items():
        if not info.get("learning") or not info.get("train_run"):
            continue
        try:
            if find_run(runs_dir, info["train_run"]).status != "done":
                continue
        except RunNotFound:
            continue
        finished[_training_key(source, group)] = info["train_run"]
    linked = 0
    for group, info in state.groups.items():
        if not info["learning"]:
            continue
        run_id = finished.get(_training_key(state, group))
        if run_id:
            info.update(train_run=run_id, train_status="done", reused_from=source.id)
            linked += 1
    return linked


def reconcile(state: SweepState, runs_dir: str | Path) -> None:
    """Bring sweep.json in line with the registry: tagged runs that finished count (a killed parent may
    not have recorded them); a training run that was interrupted is remembered for resuming."""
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
