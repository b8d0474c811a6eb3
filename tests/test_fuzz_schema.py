"""Issue 37, item 3: recipes and `--set` overrides generated from the recipe's pydantic schema, then
mutated (wrong types, extremes, NaN/inf, deep nesting, huge strings, unicode, empty collections). Whatever
comes out, `recipe check` succeeds or raises a DctError with exit code 2, and the recipes it accepts run a
10-step evaluation (the shortest window) that succeeds or is refused with exit 2 and one red line, leaving
the registry whole. Anything else (a TypeError, a RecursionError, exit 1) fails the test.

The fast subset runs 100 examples; `-m fuzz` runs the 500-example profile."""

from __future__ import annotations

import secrets
import types
import typing
from pathlib import Path

import annotated_types as at
import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from dct.core.errors import DctError
from dct.core.recipe import Recipe, load_recipe
from dct.loops.validate import check_recipe
from dct.methods import METHODS
from tests.helpers import CACC, accepted_or_one_red_line, registry_is_whole

SETTINGS = settings(deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])  # fmt: skip
CLASSICAL = [name for name, m in METHODS.items() if not m.learns]


def _strip(tp):
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _bounds(metadata) -> tuple[float | None, float | None]:
    lo = hi = None
    for m in metadata:
        if isinstance(m, at.Ge | at.Gt):
            lo = m.ge if isinstance(m, at.Ge) else m.gt
        if isinstance(m, at.Le | at.Lt):
            hi = m.le if isinstance(m, at.Le) else m.lt
    return lo, hi


def valid_values(tp, metadata=()) -> st.SearchStrategy:
    """Values the schema's type and bounds allow (the validators across fields may still refuse them)."""
    if typing.get_origin(tp) is typing.Annotated:
        inner, *meta = typing.get_args(tp)
        return valid_values(inner, (*metadata, *meta))
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return st.one_of(*(st.none() if a is type(None) else valid_values(a, metadata) for a in args))
    if origin is typing.Literal:
        return st.sampled_from(args)
    if origin is list:
        return st.lists(valid_values(args[0]), max_size=3)
    if origin is tuple:
        return st.tuples(*(valid_values(a) for a in args)).map(list)
    lo, hi = _bounds(metadata)
    if tp is bool:
        return st.booleans()
    if tp is int:
        return st.integers(int(lo) if lo is not None else -1000, int(min(hi, 10**6)) if hi is not None else 10**6)
    if tp is float:
        return st.floats(lo if lo is not None else -1e6, hi if hi is not None else 1e6, allow_nan=False)
    if tp is str:
        return st.sampled_from(["i80_0400_veh2139", "x", "name-1"])
    return st.none()


def deep(levels: int, inner) -> object:
    value = inner
    for _ in range(levels):
        value = [value]
    return value


HOSTILE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 5e-324]),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([2**63, 2**64, -(2**63) - 1, 10**40, -1, 0]),
    st.booleans(),
    st.none(),
    st.text(max_size=40),  # unicode of every plane
    st.sampled_from(["x" * 20_000, "é" * 5_000, "\u202e\u0000", "[", "{a: 1}", "~", "null", "!!binary x"]),
    st.sampled_from([[], {}, [[]], {"a": {}}]),
    st.integers(90, 160).map(lambda n: deep(n, 1)),
    st.lists(st.booleans(), min_size=1, max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
)


def _leaves(model: type[BaseModel], prefix: str = "") -> list[tuple[str, object, tuple]]:
    """(dotted path, annotation, metadata) of every leaf field of a section, the algo of path-cacc."""
    out = []
    for name, field in model.model_fields.items():
        tp = _strip(field.annotation)
        if name == "algo" and model is Recipe:
            tp = METHODS["path-cacc"].config
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            out += _leaves(tp, f"{prefix}{name}.")
        elif not (prefix == "algo." and name == "name"):
            out.append((f"{prefix}{name}", field.annotation, tuple(field.metadata)))
    return out


LEAVES = _leaves(Recipe)
SECTIONS = sorted({path.split(".")[0] for path, _, _ in LEAVES})


@st.composite
def overrides(draw) -> list[tuple[str, object]]:
    """1-4 (path, value): a schema field with a value its type allows or a hostile one, a whole section
    replaced by junk, another method, or a path the schema does not have."""
    out = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["valid", "valid", "hostile", "hostile", "section", "algo", "unknown"]))
        if kind in ("valid", "hostile"):
            path, tp, meta = draw(st.sampled_from(LEAVES))
            out.append((path, draw(valid_values(tp, meta) if kind == "valid" else HOSTILE)))
        elif kind == "section":
            out.append((draw(st.sampled_from(SECTIONS)), draw(HOSTILE)))
        elif kind == "algo":
            out.append(("algo", draw(st.sampled_from(CLASSICAL))))
        else:
            out.append((draw(st.sampled_from(["nonsense", "platoon.nope", "eval.seeds.x", "name.x"])), draw(HOSTILE)))
    return out


def yaml_value(value) -> str:
    """A value as the YAML text of one --set."""
    return yaml.safe_dump([value], default_flow_style=True, width=10**7, allow_unicode=True).strip()[1:-1]


# the evaluation every accepted recipe runs: the numpy twin, one profile, one seed, the shortest window
TINY_EVAL = ["sim.backend=numpy", "sim.envs=1", "eval.profiles=[i80_0400_veh2139]", "eval.splits=[]",
             "eval.seeds=[0]", "eval.offset_steps=0", "leader.window_steps=10", "record.scene=false"]  # fmt: skip


def check_then_evaluate(tmp_path: Path, pairs: list[tuple[str, object]]) -> None:
    sets = [f"{path}={yaml_value(value)}" for path, value in pairs]
    try:
        check_recipe(load_recipe(CACC, sets))
    except DctError as exc:
        assert exc.exit_code == 2, (sets, exc)
    tiny = [*sets, *TINY_EVAL]
    try:
        check_recipe(load_recipe(CACC, tiny))
    except DctError:
        event("refused")
        return  # refused: recipe check said so with exit 2 above or here
    event("evaluated")
    runs_dir = tmp_path / secrets.token_hex(4)
    args = [a for s in tiny for a in ("--set", s)]
    accepted_or_one_red_line("eval", CACC, *args, "-q", "--runs-dir", runs_dir)
    registry_is_whole(runs_dir)


@settings(SETTINGS, max_examples=100)
@given(pairs=overrides())
def test_schema_fuzz_recipe_check_and_eval_succeed_or_exit_2(tmp_path, pairs) -> None:
    check_then_evaluate(tmp_path, pairs)


@pytest.mark.fuzz
@pytest.mark.slow
@settings(SETTINGS, max_examples=500, derandomize=False)
@given(pairs=overrides())
def test_schema_fuzz_long_profile(tmp_path, pairs) -> None:
    check_then_evaluate(tmp_path, pairs)


@st.composite
def recipe_documents(draw) -> str:
    """A whole recipe file: the demo's sections with generated fields, some replaced by hostile values."""
    doc: dict = {"name": "fuzz", "algo": {"name": "path-cacc"}}
    for path, value in draw(overrides()):
        node = doc
        keys = path.split(".")
        for key in keys[:-1]:
            if not isinstance(node.get(key), dict):
                node[key] = {}
            node = node[key]
        node[keys[-1]] = value
    return yaml.safe_dump(doc, allow_unicode=True, width=10**7)


@settings(SETTINGS, max_examples=60)
@given(text=recipe_documents())
def test_schema_fuzz_recipe_files_check_or_exit_2(tmp_path, text) -> None:
    path = tmp_path / f"{secrets.token_hex(4)}.yaml"
    path.write_text(text, encoding="utf-8")
    try:
        check_recipe(load_recipe(path))
    except DctError as exc:
        assert exc.exit_code == 2, exc
