"""A new sweep: every cell validated, sweep.json written whole, and another sweep's finished trainings or
shipped policies linked in. It sits above store (the folder) and reconcile (the linking): store reads
and writes sweep folders, reconcile compares them with the registry, and creation needs both."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dct.registry import create_entry_dir, iso, new_id, now_utc, write_text_atomic
from dct.sweep.cells import expand_cells, validate_cells
from dct.sweep.reconcile import link_policies, link_training
from dct.sweep.spec import SweepSpec, load_sweep_file
from dct.sweep.store import POLICIES, SweepState, open_sweep, policies_to_reuse, sweeps_dir


def _initial_data(spec: SweepSpec, base: dict, text: str, sweep_file: str | Path, overrides: list[str] | None,
                  axes: list[str] | None, learning: dict[str, bool], trained_from: str | None,
                  created: str) -> dict[str, Any]:  # fmt: skip
    """sweep.json of a sweep nothing has run of yet."""
    data: dict[str, Any] = {
        "id": None,
        "name": spec.name,
        "created": created,
        "updated": None,
        "status": "pending",
        "sweep_file": str(sweep_file),
        "sweep_text": text,
        "spec": spec.model_dump(mode="json", by_alias=True),
        "base_recipe": base,
        "cli_overrides": list(overrides or []),
        "cli_axes": list(axes or []),  # `spec` holds the axes they gave
        "trained_from": trained_from,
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
    return data


def create_sweep(
    sweep_file: str | Path, runs_dir: str | Path, overrides: list[str] | None = None,
    trained_from: str | None = None, axes: list[str] | None = None,
) -> SweepState:
    """Validate a sweep file and every cell, then create runs/sweeps/<id>/ with sweep.yaml and sweep.json
    (atomic: the folder appears whole, and nothing is written when a cell is invalid). `trained_from`:
    reuse that sweep's finished training runs for cells whose training recipe is the same experiment, or
    with "policies" (or a folder of policy folders) the shipped policies of such trainings."""
    spec, base, text = load_sweep_file(sweep_file, overrides, axes)
    learning = validate_cells(spec, base)
    shelf = policies_to_reuse(trained_from)
    source = open_sweep(runs_dir, trained_from) if trained_from and shelf is None else None
    created = now_utc()
    where = "the package's" if trained_from == POLICIES else str(Path(trained_from or ".").resolve())
    origin = source.id if source else (f"policies ({where})" if shelf is not None else None)
    data = _initial_data(spec, base, text, sweep_file, overrides, axes, learning, origin, iso(created))
    state = SweepState(sweeps_dir(runs_dir), data)
    if source is not None:
        link_training(state, source, runs_dir)
    if shelf is not None:
        link_policies(state, shelf[0])
        state.skipped_policies = shelf[1]  # said by the CLI; not part of sweep.json

    def fill(folder: Path, sweep_id: str) -> None:
        data["id"] = sweep_id
        state.dir = folder
        write_text_atomic(folder / "sweep.yaml", text)
        state.save()

    state.dir = create_entry_dir(sweeps_dir(runs_dir), lambda: new_id(created, spec.name), fill, "sweep")
    return state
