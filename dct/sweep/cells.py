"""The cells of a sweep: the grid's points and each cell's training and evaluation recipes."""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from typing import Any

from dct.core.errors import DctError, RecipeError
from dct.core.recipe import recipe_from_dict, set_path
from dct.sweep.spec import REGIME_AXIS, SweepSpec, cell_key, format_value


@dataclass(frozen=True)
class Cell:
    """One point of the grid: its training-axis values (the group, shared by eval-axis siblings)."""

    index: int
    key: str
    group: str
    values: dict[str, Any]
    eval_values: dict[str, Any]

    @property
    def all_values(self) -> dict[str, Any]:
        return {**self.values, **self.eval_values}


def expand_cells(spec: SweepSpec) -> list[Cell]:
    """The cartesian product of axes x eval_axes, in file order (the last axis varies fastest), less the
    cells an `exclude` rule matches."""
    names, evals = list(spec.axes), list(spec.eval_axes)
    cells: list[Cell] = []
    for point in itertools.product(*spec.axes.values()):
        values = dict(zip(names, point, strict=True))
        for eval_point in itertools.product(*spec.eval_axes.values()):
            eval_values = dict(zip(evals, eval_point, strict=True))
            if spec.excluded({**values, **eval_values}):
                continue
            cells.append(Cell(len(cells), cell_key({**values, **eval_values}), cell_key(values), values, eval_values))
    return cells


def cell_recipes(spec: SweepSpec, base: dict, cell: Cell) -> tuple[dict, dict]:
    """(training recipe dict, evaluation recipe dict) of a cell, not yet validated."""
    regime = cell.values.get(REGIME_AXIS)
    data = copy.deepcopy(base if regime is None else spec.regimes[regime])
    for path, value in spec.overrides.items():
        set_path(data, path, value)
    for path, value in cell.values.items():
        if path != REGIME_AXIS:  # not a recipe field: it chose the recipe above
            set_path(data, path, spec.algo_section(value, regime) if path == "algo" else value)
    if "algo" in cell.values:
        for path, value in spec.algo_set.get(format_value(cell.values["algo"]), {}).items():
            set_path(data, path, value)
    algo = data.get("algo")
    algo_name = algo.get("name") if isinstance(algo, dict) else None
    if spec.algo_variant(cell.values.get("algo")) is not None:
        algo_name = cell.values["algo"]  # acc-tuned: its runs say which variant they are
    stem = spec.name if regime is None else f"{spec.name}-{regime}"
    data["name"] = f"{stem}-{algo_name}" if isinstance(algo_name, str) else stem
    evaluation = copy.deepcopy(data)
    for path, value in {**spec.eval_overrides, **cell.eval_values}.items():
        set_path(evaluation, path, value)
    return data, evaluation


def validate_cells(spec: SweepSpec, base: dict) -> dict[str, bool]:
    """Validate every cell's recipes (schema and runnability); returns group -> learns. Raises
    RecipeError naming the first bad cell, before anything is written."""
    from dct.loops.validate import check_recipe, check_training

    learning: dict[str, bool] = {}
    for cell in expand_cells(spec):
        try:
            train_dict, eval_dict = cell_recipes(spec, base, cell)
            train_recipe = recipe_from_dict(train_dict, source="recipe")
            eval_recipe = recipe_from_dict(eval_dict, source="eval recipe")
            check_recipe(eval_recipe)
            if train_recipe.is_learning:
                check_recipe(train_recipe)
                check_training(train_recipe)
        except DctError as exc:
            raise RecipeError(f"sweep {spec.name}, cell {cell.key}: {exc}") from None
        learning[cell.group] = train_recipe.is_learning
    return learning


def comparable_recipe(data: dict) -> dict:
    """A recipe's resolved form without its name, record.scene and record.scene_envs (whether and which
    3D view was logged changes no number): two training runs with equal forms are the same experiment (used to reuse
    another sweep's training)."""
    dump = recipe_from_dict(data).model_dump(mode="json")
    dump.pop("name", None)
    dump.get("record", {}).pop("scene", None)
    dump.get("record", {}).pop("scene_envs", None)
    return dump
