"""sweep.json against the registry: what finished counts (even if sweep.json missed it), and another
sweep's finished training, or a shipped policy of it, is reused for the same experiment."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from dct.core.errors import RecipeError, RunNotFound
from dct.registry import find_run, list_runs
from dct.sweep.cells import comparable_recipe

if TYPE_CHECKING:
    from dct.policies.bundle import ShippedPolicy
    from dct.sweep.store import SweepState


def _training_recipe(state: SweepState, group: str) -> dict:
    """The group's training recipe as experiments are compared: name aside."""
    key = next(c["key"] for c in state.cells if c["group"] == group)
    return comparable_recipe(state.recipes(key)[0])


def _key(recipe: dict) -> str:
    return json.dumps(recipe, sort_keys=True)


def _training_key(state: SweepState, group: str) -> str:
    return _key(_training_recipe(state, group))


def link_training(state: SweepState, source: SweepState, runs_dir: str | Path) -> int:
    """Point learning groups of `state` at `source`'s finished training runs of the same experiment;
    returns how many were linked."""
    finished: dict[str, str] = {}
    shipped: dict[str, dict] = {}  # source groups that a shipped policy stood in for: the same policy here
    for group, info in source.groups.items():
        if info.get("learning") and info.get("policy") and info.get("train_status") == "done":
            shipped[_training_key(source, group)] = info["policy"]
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
        key = _training_key(state, group)
        if finished.get(key):
            info.update(train_run=finished[key], train_status="done", reused_from=source.id)
            linked += 1
        elif key in shipped:
            info.update(train_run=None, train_status="done", policy=shipped[key],
                        reused_from=f"{source.id} (policy {shipped[key]['name']})")  # fmt: skip
            linked += 1
    return linked


def policy_ref(policy: ShippedPolicy) -> dict:
    """How a sweep group or a run records a shipped policy: name, folder, and its weights' sha256."""
    return {"name": policy.name, "folder": str(policy.folder.resolve()), "sha256": policy.meta["sha256"]}


def link_policies(state: SweepState, policies: list[ShippedPolicy]) -> int:
    """Point learning groups of `state` at shipped policies of the same experiment: one that ran the
    whole training budget stands in for the training (its cells are evaluated on it, nothing is
    trained); else the furthest one that ships its training state (state.pt) is where the group's
    training resumes. A policy exported at an earlier checkpoint without its state is of no use.
    Returns how many groups were linked."""
    from dct.core.recipe import load_recipe_dict

    by_key: dict[str, list[ShippedPolicy]] = {}
    for policy in policies:
        try:
            key = _key(comparable_recipe(load_recipe_dict(policy.recipe_path)))
        except (RecipeError, OSError):
            continue  # a policy this dct no longer reads cannot be the same experiment
        by_key.setdefault(key, []).append(policy)
    linked = 0
    for group, info in state.groups.items():
        if not info["learning"]:
            continue
        recipe = _training_recipe(state, group)
        total = recipe["train"]["total_steps"]
        found = sorted(by_key.get(_key(recipe), []), key=lambda p: int(p.meta["env_steps"]), reverse=True)
        done = next((p for p in found if int(p.meta["env_steps"]) >= total), None)
        partial = next((p for p in found if p.has_state), None)
        if done is not None:
            info.update(train_run=None, train_status="done", policy=policy_ref(done), reused_from=f"policy {done.name}")
        elif partial is not None:
            steps = int(partial.meta["env_steps"])
            info.update(start_from=policy_ref(partial), reused_from=f"policy {partial.name}'s state at {steps:,} env steps")
        else:
            continue
        linked += 1
    return linked


def adopt_finished(state: SweepState, runs_dir: str | Path) -> None:
    """Finished runs tagged with the sweep count, even where sweep.json missed them (its parent was killed
    before it recorded them, or the cell ran outside it), the newest of a cell winning. Changes nothing
    else, so it may read a sweep that is still running (`dct report` does)."""
    _follow_registry(state, runs_dir, unfinished=False)


def reconcile(state: SweepState, runs_dir: str | Path) -> None:
    """Bring sweep.json in line with the registry before this process runs the sweep: finished runs count
    (adopt_finished); a training run that was interrupted is remembered for resuming; what was running
    is interrupted (its process is gone: this call owns the sweep now)."""
    _follow_registry(state, runs_dir, unfinished=True)
    for cell in state.cells:
        if cell["status"] == "running":
            cell["status"] = "interrupted"
    for group in state.groups.values():
        if group.get("train_status") == "running":
            group["train_status"] = "interrupted"


def _follow_registry(state: SweepState, runs_dir: str | Path, unfinished: bool) -> None:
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
            elif unfinished:
                group.update(train_run=row["id"], train_status="interrupted")
