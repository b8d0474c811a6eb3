"""Sweep folders under runs/sweeps/: sweep.json (spec, base recipe, groups, cells, commands), lookup by
id or prefix, listing (creation, which links other sweeps' trainings, is dct.sweep.create)."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from dct.core.errors import DctError, RecipeError, RunNotFound
from dct.core.safeload import load_json
from dct.registry import (
    find_entry,
    now_iso,
    write_json_atomic,
)
from dct.sweep.cells import Cell, cell_recipes, expand_cells
from dct.sweep.spec import SweepSpec

SWEEPS_SUBDIR = "sweeps"  # runs/sweeps/<id>/sweep.json: list_runs skips it (no run.json inside)


class SweepNotFound(RunNotFound):
    """No sweep matches the given id or prefix."""


def sweeps_dir(runs_dir: str | Path) -> Path:
    return Path(runs_dir) / SWEEPS_SUBDIR


class SweepState:
    """A sweep's folder and its sweep.json (spec, base recipe, groups, cells, commands)."""

    def __init__(self, sweep_dir: Path, data: dict):
        self.dir = Path(sweep_dir)
        self.data = data
        for group in data["groups"].values():
            _policy_as_record(group)
        self.spec = SweepSpec.model_validate(data["spec"])
        self._cells = {c.key: c for c in expand_cells(self.spec)}
        self.skipped_policies: list[str] = []  # --trained-from policies that did not read ("name: why")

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
        self.data["updated"] = now_iso()
        write_json_atomic(self.path, self.data)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.cells:
            out[c["status"]] = out.get(c["status"], 0) + 1
        return out

    def __repr__(self) -> str:
        return f"SweepState({self.id!r}, {self.counts()})"


def _policy_as_record(group: dict) -> None:
    """A group written by dct before 2026-12-22 names its shipped policy in three flat fields; today it
    is one record, {name, folder, sha256}, as `start_from` and a run's `started_from` are."""
    if isinstance(group.get("policy"), str):
        group["policy"] = {"name": group["policy"], "folder": group.pop("policy_dir", None),
                           "sha256": group.pop("policy_sha256", None)}  # fmt: skip


POLICIES = "policies"  # --trained-from policies: the package's shipped policies (dct policies)


def policies_to_reuse(trained_from: str | None) -> tuple[list, list[str]] | None:
    """(readable policies, "name: why" of the unreadable ones) that `--trained-from` names: "policies"
    (the package's), a folder holding policy folders, or one policy folder; None when it names a sweep
    (or nothing). A path that is not there is a RecipeError, not a sweep id to look up."""
    from dct.policies.bundle import META_FILE
    from dct.policies.catalog import readable_policies, shipped_root

    if trained_from is None:
        return None
    if trained_from == POLICIES:
        return readable_policies(shipped_root())
    folder = Path(trained_from)
    if (folder / META_FILE).is_file():  # one policy folder: its parent's, that one only
        good, bad = readable_policies(folder.resolve().parent)
        return [p for p in good if p.folder.name == folder.resolve().name], [b for b in bad if b.startswith(f"{folder.name}:")]
    if folder.is_dir():
        return readable_policies(folder.resolve())
    if "/" in trained_from or trained_from.startswith("."):
        raise RecipeError(f"--trained-from {trained_from}: no such folder of policies (nor a sweep id)")
    return None


def _is_sweep(folder: Path) -> bool:
    return (folder / "sweep.json").is_file()


def find_sweep_dir(runs_dir: str | Path, id_or_prefix: str) -> Path:
    """The folder of the sweep with this id, or the only one whose id starts with it."""
    return find_entry(sweeps_dir(runs_dir), id_or_prefix, _is_sweep, "sweep", SweepNotFound, SweepNotFound)


def _read(sweep_dir: Path) -> SweepState:
    return SweepState(sweep_dir, load_json((sweep_dir / "sweep.json").read_bytes(), "sweep.json", ValueError))


def open_sweep(runs_dir: str | Path, id_or_prefix: str) -> SweepState:
    sweep_dir = find_sweep_dir(runs_dir, id_or_prefix)
    try:
        return _read(sweep_dir)
    except (OSError, ValueError, KeyError, ValidationError) as exc:
        raise DctError(f"sweep {sweep_dir.name}: sweep.json cannot be read: {exc}") from None


def list_sweeps(runs_dir: str | Path) -> list[SweepState]:
    """Every readable sweep, newest first."""
    root = sweeps_dir(runs_dir)
    out = []
    for p in sorted(root.iterdir(), reverse=True) if root.is_dir() else []:
        if p.name.startswith("."):  # a sweep being created
            continue
        try:
            out.append(_read(p))
        except (OSError, ValueError, KeyError, ValidationError):
            continue
    return out
