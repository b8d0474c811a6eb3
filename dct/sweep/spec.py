"""The sweep file: its model (base recipe, axes, overrides), cell keys, and loading it from disk."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from dct.core.errors import RecipeError
from dct.core.recipe import FIELD_PATH, load_recipe_dict, parse_overrides, parse_yaml

_EVAL_FORBIDDEN = ("algo", "name")  # a trained policy is evaluated with the method it was trained as
REGIME_AXIS = "regime"  # the axis whose values name `regimes` entries: a whole recipe per value


class SweepSpec(BaseModel):
    """One sweep file: a base recipe, the axes of the grid, and the overrides every cell shares."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    name: str = Field(..., pattern=r"^[a-z0-9][a-z0-9_.-]{0,39}$", description="slug used in the sweep id")
    description: str = Field("", description="free text, copied into the report")
    base: str = Field(..., description="base recipe path, relative to the sweep file")
    role: Literal["tables", "robustness"] = Field(
        "tables", description="what the report makes of it: tables and figures, or the robustness grid"
    )
    axes: dict[str, list[Any]] = Field(default_factory=dict, description="field path -> values (training)")
    eval_axes: dict[str, list[Any]] = Field(
        default_factory=dict, description="field path -> values applied at evaluation only"
    )
    overrides: dict[str, Any] = Field(default_factory=dict, alias="set", description="every cell")
    eval_overrides: dict[str, Any] = Field(default_factory=dict, description="every cell's evaluation")
    algo_files: dict[str, str | dict[str, Any]] = Field(
        default_factory=dict,
        description="`<algo name>-<variant>` -> recipe file (relative to the sweep file): an `algo` axis value "
        "of that name is the file's algo section (e.g. acc-tuned: ../paper/tuned/acc.yaml); once loaded, "
        "the section itself, so sweep.json keeps what ran",
    )

    regimes: dict[str, str | dict[str, Any]] = Field(
        default_factory=dict,
        description="regime name -> recipe file (relative to the sweep file): a `regime` axis value of that "
        "name is the cell's base recipe instead of `base` (its algo section replaced by the algo axis); once "
        "loaded, the recipe itself, so sweep.json keeps what ran",
    )
    algo_set: dict[str, dict[str, Any]] = Field(
        default_factory=dict,
        description="`algo` axis value -> overrides of its cells only, after `set` and the axes (e.g. a "
        "smaller training budget for one method, named by an algo_files variant such as leb-marl-100k)",
    )
    exclude: list[dict[str, list[Any]]] = Field(
        default_factory=list,
        description="cells left out of the grid: each entry maps axes to values, and a cell whose value of "
        "every named axis is among them is dropped (e.g. {algo: [d3pg-100k], seed: [1, 2]})",
    )

    @field_validator("axes", "eval_axes", "overrides", "eval_overrides")
    @classmethod
    def _paths(cls, value: dict) -> dict:
        for path in value:
            if not FIELD_PATH.match(path):
                raise ValueError(f"{path!r} is not a field path like channel.impair.loss.p")
            if path == "name":
                raise ValueError("the recipe name is set by the sweep (<sweep name>-<algo name>)")
        return value

    @field_validator("axes", "eval_axes")
    @classmethod
    def _values(cls, value: dict) -> dict:
        for path, values in value.items():
            if not values:
                raise ValueError(f"axis {path} has no values")
            keys = [format_value(v) for v in values]
            if len(set(keys)) != len(keys):
                raise ValueError(f"axis {path} repeats a value")
        return value

    @field_validator("algo_files")
    @classmethod
    def _algo_names(cls, value: dict) -> dict:
        for key, section in value.items():
            if not re.fullmatch(r"[a-z0-9][a-z0-9_.-]*-[a-z0-9_.]+", key):
                raise ValueError(f"algo_files: {key!r} is not <algo name>-<variant> (e.g. acc-tuned)")
            if isinstance(section, dict) and not key.startswith(f"{section.get('name')}-"):
                raise ValueError(f"algo_files: {key!r} names a {section.get('name')!r} algo section; "
                                 f"call it {section.get('name')}-<variant>")  # fmt: skip
        return value

    def algo_section(self, value: Any) -> Any:
        """An `algo` axis value as set_path takes it: the named section of algo_files, else the value."""
        named = self.algo_files.get(value) if isinstance(value, str) else None
        return value if named is None else named

    def algo_variant(self, value: Any) -> str | None:
        """The variant an `algo` axis value names (`acc-tuned` -> `tuned`), None for a method or section."""
        section = self.algo_files.get(value) if isinstance(value, str) else None
        return value[len(section["name"]) + 1:] if isinstance(section, dict) else None

    @model_validator(mode="after")
    def _regimes(self) -> SweepSpec:
        if REGIME_AXIS in self.eval_axes:
            raise ValueError("the regime axis changes the whole recipe: put it in axes, not eval_axes")
        if REGIME_AXIS in self.axes:
            unknown = [v for v in self.axes[REGIME_AXIS] if not isinstance(v, str) or v not in self.regimes]
            if unknown:
                raise ValueError(f"axis regime: {', '.join(map(str, unknown))} not in regimes "
                                 f"({', '.join(self.regimes) or 'none given'})")  # fmt: skip
        elif self.regimes:
            raise ValueError("regimes are named by a `regime` axis: add one to axes")
        for name in self.regimes:
            if not re.fullmatch(r"[a-z0-9][a-z0-9_.-]*", name):
                raise ValueError(f"regimes: {name!r} is not a slug (lower case, digits, . _ -)")
        algos = [format_value(v) for v in self.axes.get("algo", [])]
        for key in self.algo_set:
            if key not in algos:
                raise ValueError(f"algo_set: {key!r} is not a value of the algo axis")
            for path in self.algo_set[key]:
                if not FIELD_PATH.match(path) or path.split(".")[0] in ("name", "algo"):
                    raise ValueError(f"algo_set {key}: {path!r} is not a field path other than name and algo")
        for rule in self.exclude:
            for path, values in rule.items():
                if path not in self.axes and path not in self.eval_axes:
                    raise ValueError(f"exclude: {path!r} is not an axis")
                if not isinstance(values, list) or not values:
                    raise ValueError(f"exclude: {path} needs a list of values")
        return self

    def excluded(self, values: dict[str, Any]) -> bool:
        """Whether a cell with these axis values is left out of the grid (an `exclude` rule matches it)."""
        return any(
            all(path in values and format_value(values[path]) in {format_value(v) for v in wanted}
                for path, wanted in rule.items())
            for rule in self.exclude
        )  # fmt: skip

    @model_validator(mode="after")
    def _disjoint(self) -> SweepSpec:
        both = set(self.axes) & set(self.eval_axes)
        if both:
            raise ValueError(f"{', '.join(sorted(both))}: an axis is either in axes or in eval_axes")
        for path in (*self.eval_axes, *self.eval_overrides):
            if path.split(".")[0] in _EVAL_FORBIDDEN:
                raise ValueError(f"{path}: algo cannot change at evaluation (put it in axes)")
        return self


def format_value(value: Any) -> str:
    """An axis value as it appears in cell keys: strings bare, everything else compact JSON."""
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def cell_key(values: dict[str, Any]) -> str:
    """`algo=dwoc,seed=0`: the axis values of a cell in axis order ('base' for a grid without axes)."""
    return ",".join(f"{k}={format_value(v)}" for k, v in values.items()) or "base"


def _format_errors(exc: ValidationError, source: str) -> str:
    parts = [f"{'.'.join(str(p) for p in e['loc']) or '(top)'}: {e['msg']}" for e in exc.errors()]
    return f"{source}: " + "; ".join(parts)


def _validate(data: dict, source: str) -> SweepSpec:
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise RecipeError(_format_errors(exc, source)) from None


def narrow_axes(spec: SweepSpec, items: list[str] | None, source: str) -> SweepSpec:
    """The spec with some axes' values replaced (`--axis seed=[1,2]`): a slice of the file's grid, or
    values beside it. Only an axis the file has (in axes or eval_axes) can be given, so a typo cannot
    add a dimension the file never meant."""
    given = parse_overrides(items)
    if not given:
        return spec
    axes, eval_axes = dict(spec.axes), dict(spec.eval_axes)
    for path, values in given.items():
        table = axes if path in axes else eval_axes if path in eval_axes else None
        if table is None:
            known = ", ".join([*spec.axes, *spec.eval_axes]) or "none"
            raise RecipeError(f"--axis {path}: {source} has no such axis (its axes: {known})")
        table[path] = [] if values is None else values if isinstance(values, list) else [values]
    return _validate({**spec.model_dump(by_alias=True), "axes": axes, "eval_axes": eval_axes},
                     f"{source} with --axis")  # fmt: skip


def load_sweep_file(
    path: str | Path, overrides: list[str] | None = None, axes: list[str] | None = None
) -> tuple[SweepSpec, dict, str]:
    """(spec, base recipe dict, sweep file text); `overrides` (`--set a.b=v`, the recipe grammar) join
    the file's `set` and are checked by the same rules; `axes` (`--axis seed=[1,2]`) replace the values
    of axes the file has (narrow_axes)."""
    p = Path(path)
    if not p.is_file():
        raise RecipeError(f"sweep file not found: {p}")
    text = p.read_text()
    data = parse_yaml(text, source=str(p))
    if not isinstance(data, dict):
        raise RecipeError(f"{p}: a sweep file is a mapping (name, base, axes, ...)")
    spec = _validate(data, str(p))
    extra = parse_overrides(overrides)
    if extra:
        merged = {**spec.model_dump(by_alias=True), "set": {**spec.overrides, **extra}}
        spec = _validate(merged, f"{p} with --set")
    spec = narrow_axes(spec, axes, str(p))
    base = load_recipe_dict((p.parent / spec.base).resolve())
    if spec.algo_files:
        sections = {key: _algo_of_file(p.parent / ref, key) if isinstance(ref, str) else ref
                    for key, ref in spec.algo_files.items()}  # fmt: skip
        spec = _validate({**spec.model_dump(by_alias=True), "algo_files": sections}, str(p))
    if spec.regimes:
        recipes = {name: _recipe_of_file(p.parent / ref, name) if isinstance(ref, str) else ref
                   for name, ref in spec.regimes.items()}  # fmt: skip
        spec = _validate({**spec.model_dump(by_alias=True), "regimes": recipes}, str(p))
    return spec, base, text


def _recipe_of_file(path: Path, name: str) -> dict:
    """A regime's recipe (a dict, not yet validated: each cell validates its own)."""
    if not path.is_file():
        raise RecipeError(f"regimes: {name}: recipe file not found: {path}")
    return load_recipe_dict(path.resolve())


def _algo_of_file(path: Path, key: str) -> dict:
    """The algo section of a recipe file named in algo_files."""
    if not path.is_file():
        raise RecipeError(f"algo_files: {key}: recipe file not found: {path}")
    algo = load_recipe_dict(path.resolve()).get("algo")
    if not isinstance(algo, dict) or not isinstance(algo.get("name"), str):
        raise RecipeError(f"algo_files: {key}: {path} has no algo section with a name")
    return algo
