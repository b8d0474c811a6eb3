"""The sweep file: its model (base recipe, axes, overrides), cell keys, and loading it from disk."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from dct.core.errors import RecipeError
from dct.core.recipe import (
    FIELD_PATH,
    load_recipe_dict,
    parse_overrides,
    parse_yaml,
    recipe_from_dict,
    set_path,
)

_EVAL_FORBIDDEN = ("algo", "name")  # a trained policy is evaluated with the method it was trained as
REGIME_AXIS = "regime"  # the axis whose values name `regimes` entries: a whole recipe per value
DEFAULT_REGIME = "default"  # in a per-regime algo_files entry: the file of every regime it does not name
# what a recipe's gains were tuned on: everything but these (the seed and the budgets of training and
# evaluation do not change the episodes' physics, channel or leaders)
_NOT_SETTING = ("name", "algo", "seed", "train", "eval", "record")


def is_per_regime(entry: Any) -> bool:
    """An algo_files entry that maps regime names (and `default`) to files or sections, not one section."""
    return isinstance(entry, dict) and "name" not in entry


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
        "of that name is the file's algo section (e.g. acc-tuned: ../paper/tuned/acc.yaml); with a regime "
        "axis, also a mapping regime name -> file plus `default: file` for the regimes it does not name "
        "(gains tuned per regime); once loaded, the sections themselves, so sweep.json keeps what ran",
    )
    algo_origins: dict[str, dict[str, dict[str, Any]]] = Field(
        default_factory=dict,
        description="written when the sweep file is read, not in it: per algo_files entry read from a file, "
        "per regime (`default` without a regime axis), the recipe its gains come from: {file, recipe (its "
        "name), tuned (a `dct tune` result), setting (what it was tuned on), here (tuned on this very "
        "regime: the file's recipe is the regime's, algo, seed and budgets aside)}; an inline section of a "
        "per-regime entry has file null and tuned false",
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
        for key, entry in value.items():
            if not re.fullmatch(r"[a-z0-9][a-z0-9_.-]*-[a-z0-9_.]+", key):
                raise ValueError(f"algo_files: {key!r} is not <algo name>-<variant> (e.g. acc-tuned)")
            if is_per_regime(entry) and not entry:
                raise ValueError(f"algo_files: {key}: an empty mapping (regime name -> file, and default: file)")
            for where, section in _entry_items(key, entry):
                if isinstance(section, dict) and not isinstance(section.get("name"), str):
                    raise ValueError(f"algo_files: {where}: neither a recipe file nor an algo section with a name")
                if isinstance(section, dict) and not key.startswith(f"{section['name']}-"):
                    raise ValueError(f"algo_files: {where} names a {section['name']!r} algo section; "
                                     f"call it {section['name']}-<variant>")  # fmt: skip
                if not isinstance(section, str | dict):
                    raise ValueError(f"algo_files: {where}: neither a recipe file nor an algo section")
        return value

    def algo_section(self, value: Any, regime: str | None = None) -> Any:
        """An `algo` axis value as set_path takes it: the named section of algo_files (for a per-regime
        entry, the regime's, else its default), else the value itself."""
        named = self.algo_files.get(value) if isinstance(value, str) else None
        if named is None:
            return value
        return named.get(regime, named.get(DEFAULT_REGIME)) if is_per_regime(named) else named

    def algo_variant(self, value: Any) -> str | None:
        """The variant an `algo` axis value names (`acc-tuned` -> `tuned`), None for a method or section."""
        entry = self.algo_files.get(value) if isinstance(value, str) else None
        sections = [s for _, s in _entry_items(value, entry) if isinstance(s, dict)] if entry is not None else []
        return value[len(sections[0]["name"]) + 1:] if sections else None

    def algo_origin(self, value: Any, regime: str | None = None) -> dict[str, Any] | None:
        """Where the gains of an `algo` axis value on `regime` come from (algo_origins), None where they
        come from no file (a method at its defaults, an inline entry) or the sweep predates the record; a
        per-regime entry's inline section has an origin with file None."""
        origins = self.algo_origins.get(value) if isinstance(value, str) else None
        return None if origins is None else origins.get(regime if regime is not None else DEFAULT_REGIME)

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
            if name == DEFAULT_REGIME:
                raise ValueError(f"regimes: {name!r} is reserved (a per-regime algo_files entry's fallback)")
        for key, entry in self.algo_files.items():
            if not is_per_regime(entry):
                continue
            if REGIME_AXIS not in self.axes:
                raise ValueError(f"algo_files: {key} maps regimes to files (a mapping without `name`), but the "
                                 "sweep has no regime axis")  # fmt: skip
            unknown = [r for r in entry if r != DEFAULT_REGIME and r not in self.regimes]
            if unknown:
                raise ValueError(f"algo_files: {key}: {', '.join(unknown)} not in regimes "
                                 f"({', '.join(self.regimes) or 'none given'})")  # fmt: skip
            missing = [r for r in self.axes[REGIME_AXIS] if r not in entry]
            if missing and DEFAULT_REGIME not in entry:
                raise ValueError(f"algo_files: {key}: no file for regime {', '.join(missing)} (name it, or give "
                                 f"{DEFAULT_REGIME}: FILE)")  # fmt: skip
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


def _entry_items(key: str, entry: Any) -> list[tuple[str, Any]]:
    """(where, file or section) of an algo_files entry: one, or one per regime of a per-regime entry."""
    if is_per_regime(entry):
        return [(f"{key}.{regime}", section) for regime, section in entry.items()]
    return [(key, entry)]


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
    dumped = spec.model_dump(by_alias=True)
    if "algo" in given:  # a slice of the algo axis leaves the settings of the values it drops unused
        kept = {format_value(v) for v in axes.get("algo", [])}
        dumped["algo_set"] = {k: v for k, v in dumped.get("algo_set", {}).items() if k in kept}
    return _validate({**dumped, "axes": axes, "eval_axes": eval_axes}, f"{source} with --axis")


def is_sweep_file(path: str | Path) -> bool:
    """Whether the YAML file at `path` is a sweep file rather than a recipe: a mapping with a `base`
    recipe and no `algo` section (a recipe always has `algo` and never `base`). False for anything
    unreadable, which the recipe loader then reports."""
    try:
        data = parse_yaml(Path(path).read_text(), source=str(path))
    except (OSError, UnicodeDecodeError, RecipeError):
        return False
    return isinstance(data, dict) and "base" in data and "algo" not in data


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
    if "algo_origins" in data:
        raise RecipeError(f"{p}: algo_origins is written by dct sweep from algo_files, not given in a sweep file")
    spec = _validate(data, str(p))
    extra = parse_overrides(overrides)
    if extra:
        merged = {**spec.model_dump(by_alias=True), "set": {**spec.overrides, **extra}}
        spec = _validate(merged, f"{p} with --set")
    spec = narrow_axes(spec, axes, str(p))
    base = load_recipe_dict((p.parent / spec.base).resolve())
    if spec.regimes:
        recipes = {name: _recipe_of_file(p.parent / ref, name) if isinstance(ref, str) else ref
                   for name, ref in spec.regimes.items()}  # fmt: skip
        spec = _validate({**spec.model_dump(by_alias=True), "regimes": recipes}, str(p))
    if spec.algo_files:
        files: dict[str, dict] = {}  # each file read once: ref as written -> its recipe

        def recipe_of(ref: str, where: str) -> dict:
            if ref not in files:
                files[ref] = _recipe_with_algo(p.parent / ref, where)
            return files[ref]

        sections = {
            key: {regime: recipe_of(ref, f"{key}.{regime}")["algo"] if isinstance(ref, str) else ref
                  for regime, ref in entry.items()} if is_per_regime(entry)
            else recipe_of(entry, key)["algo"] if isinstance(entry, str) else entry
            for key, entry in spec.algo_files.items()
        }  # fmt: skip
        origins = _origins(spec, base, files)
        spec = _validate({**spec.model_dump(by_alias=True), "algo_files": sections, "algo_origins": origins}, str(p))
    return spec, base, text


def _setting(recipe: dict, overrides: dict) -> dict | None:
    """What a recipe's gains are tuned on (its resolved form less _NOT_SETTING), the sweep's `set` applied;
    None where it does not resolve (the cell's own validation says why)."""
    data = json.loads(json.dumps(recipe))
    for path, value in overrides.items():
        if path.split(".")[0] not in _NOT_SETTING:
            set_path(data, path, value)
    try:
        dump = recipe_from_dict(data).model_dump(mode="json")
    except RecipeError:
        return None
    return {k: v for k, v in dump.items() if k not in _NOT_SETTING}


def setting_name(recipe_name: str, algo_name: str) -> str:
    """What a tuned recipe's name says it was tuned on: `paper-acc-tuned` -> `paper`,
    `regime-headway-0.3-tuned` -> `regime-headway-0.3` (the name less `-tuned` and the method's name)."""
    stem = recipe_name.removesuffix("-tuned")
    return stem.removesuffix(f"-{algo_name}") or stem


def _origins(spec: SweepSpec, base: dict, files: dict[str, dict]) -> dict[str, dict[str, dict]]:
    """algo_origins (see the field) of the entries read from files, against each regime's recipe (the
    base without a regime axis), the sweep's `set` applied to both."""
    regimes = list(spec.axes.get(REGIME_AXIS, [])) or [DEFAULT_REGIME]
    settings = {r: _setting(spec.regimes.get(r, base), spec.overrides) for r in regimes}
    out: dict[str, dict[str, dict]] = {}
    for key, entry in spec.algo_files.items():
        for regime in regimes:
            ref = entry.get(regime, entry.get(DEFAULT_REGIME)) if is_per_regime(entry) else entry
            if not isinstance(ref, str):
                if is_per_regime(entry):  # an inline section beside tuned files: gains nobody tuned
                    out.setdefault(key, {})[regime] = {"file": None, "recipe": None, "tuned": False,
                                                       "setting": None, "here": False}  # fmt: skip
                continue
            recipe = files[ref]
            name = str(recipe.get("name", ""))
            mine = _setting(recipe, spec.overrides)
            out.setdefault(key, {})[regime] = {
                "file": ref, "recipe": name, "tuned": name.endswith("-tuned"),
                "setting": setting_name(name, recipe["algo"]["name"]),
                "here": mine is not None and mine == settings[regime],
            }  # fmt: skip
    return out


def _recipe_of_file(path: Path, name: str) -> dict:
    """A regime's recipe (a dict, not yet validated: each cell validates its own)."""
    if not path.is_file():
        raise RecipeError(f"regimes: {name}: recipe file not found: {path}")
    return load_recipe_dict(path.resolve())


def _recipe_with_algo(path: Path, key: str) -> dict:
    """A recipe file named in algo_files (a dict, not yet validated), which has an algo section with a name."""
    if not path.is_file():
        raise RecipeError(f"algo_files: {key}: recipe file not found: {path}")
    recipe = load_recipe_dict(path.resolve())
    algo = recipe.get("algo")
    if not isinstance(algo, dict) or not isinstance(algo.get("name"), str):
        raise RecipeError(f"algo_files: {key}: {path} has no algo section with a name")
    return recipe
