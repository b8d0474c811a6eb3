"""The sweep file: its model (base recipe, axes, overrides), cell keys, and loading it from disk."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from dct.errors import RecipeError
from dct.recipe import FIELD_PATH, load_recipe_dict, parse_overrides, parse_yaml

_EVAL_FORBIDDEN = ("algo", "name")  # a trained policy is evaluated with the method it was trained as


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


def load_sweep_file(path: str | Path, overrides: list[str] | None = None) -> tuple[SweepSpec, dict, str]:
    """(spec, base recipe dict, sweep file text); `overrides` (`--set a.b=v`, the recipe grammar) join
    the file's `set` and are checked by the same rules."""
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
    base = load_recipe_dict((p.parent / spec.base).resolve())
    return spec, base, text
