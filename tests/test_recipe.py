"""Recipes: strict YAML, validation errors that name the field, overrides, schema; every bundled recipe validates."""

from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from dct.core.errors import RecipeError
from dct.core.recipe import (
    apply_overrides,
    load_recipe,
    parse_yaml,
    recipe_from_dict,
    recipe_schema,
    recipe_to_yaml,
    upgrade_stored,
)
from dct.loops.validate import check_recipe
from dct.methods import CLASSICAL_ALGOS, LEARNING_ALGOS, METHOD_LABELS, METHODS

RECIPES = sorted(p for p in Path("recipes").rglob("*.yaml") if "sweeps" not in p.parts)


def test_exponent_without_dot_is_a_float_and_duplicate_keys_fail():
    assert parse_yaml("a: 1e-3\nb: 3.0e-4\nc: 5\n") == {"a": 0.001, "b": 0.0003, "c": 5}
    with pytest.raises(RecipeError, match="duplicate key 'seed'"):
        parse_yaml("seed: 1\nseed: 2\n")


def test_unknown_key_names_the_field_path():
    with pytest.raises(RecipeError, match=r"channel\.abstrakt: Extra inputs"):
        recipe_from_dict({"name": "x", "algo": {"name": "acc"}, "channel": {"abstrakt": {}}})
    with pytest.raises(RecipeError, match=r"algo\.kq"):
        recipe_from_dict({"name": "x", "algo": {"name": "acc", "kq": 1}})
    with pytest.raises(RecipeError, match=r"algo"):
        recipe_from_dict({"name": "x", "algo": {"name": "pid"}})
    with pytest.raises(RecipeError, match=r"platoon\.dt_s"):
        recipe_from_dict({"name": "x", "algo": {"name": "acc"}, "platoon": {"dt_s": -1}})


def test_recipe_is_frozen():
    r = recipe_from_dict({"name": "x", "algo": {"name": "acc"}})
    with pytest.raises(ValidationError, match="frozen"):
        r.seed = 3  # type: ignore[misc]


def test_overrides_parse_values_as_yaml_and_create_sections():
    data = apply_overrides({"name": "x", "algo": {"name": "acc"}}, [
        "channel.model=abstract", "channel.abstract.loss.p=0.3", "eval.seeds=[1, 2]", "seed=7",
    ])
    r = recipe_from_dict(data)
    assert r.channel.model == "abstract" and r.channel.abstract.loss.p == 0.3
    assert r.eval.seeds == [1, 2] and r.seed == 7
    with pytest.raises(RecipeError, match="KEY.PATH=VALUE"):
        apply_overrides({}, ["novalue"])
    with pytest.raises(RecipeError, match="not a section"):
        apply_overrides({"seed": 1}, ["seed.x=2"])


def test_resolved_yaml_round_trips():
    r = recipe_from_dict({"name": "x", "algo": {"name": "dwoc", "predecessors": 2}})
    again = recipe_from_dict(parse_yaml(recipe_to_yaml(r)))
    assert again == r


def test_schema_is_json_schema_with_algo_union():
    schema = recipe_schema()
    assert schema["type"] == "object"
    text = str(schema)
    for name in METHODS:
        assert f"'{name}'" in text


def test_missing_file_is_a_recipe_error(tmp_path):
    with pytest.raises(RecipeError, match="not found"):
        load_recipe(tmp_path / "nope.yaml")


@pytest.mark.parametrize("path", RECIPES, ids=[str(p) for p in RECIPES])
def test_every_bundled_recipe_validates(path):
    recipe = load_recipe(path)
    check_recipe(recipe)


def test_paper_recipes_differ_only_in_algo():
    paper = sorted(Path("recipes/paper").glob("*.yaml"))
    assert {p.stem for p in paper} >= set(METHODS)
    dumps = []
    for p in paper:
        d = load_recipe(p).model_dump()
        d.pop("algo")
        d.pop("name")
        dumps.append(d)
    assert all(d == dumps[0] for d in dumps)


# --------------------------------------------------------------------------- the method registry
def test_the_registry_is_the_algo_union_and_every_method_has_a_label():
    assert set(LEARNING_ALGOS) | set(CLASSICAL_ALGOS) == set(METHODS)
    for name, m in METHODS.items():
        r = recipe_from_dict({"name": "x", "algo": {"name": name}})
        assert type(r.algo) is m.config and r.is_learning == m.learns and METHOD_LABELS[name] == m.label
    assert METHODS["leb-marl"].with_delay is False and METHODS["d3pg"].deterministic


@pytest.mark.parametrize(
    ("name", "field"),
    [("dec-marl", "keys"), ("dec-marl", "gumbel_tau"), ("dec-marl", "causal_grid"), ("d3pg", "init_alpha"),
     ("d3pg", "target_entropy_scale"), ("leb-marl", "gumbel_tau"), ("dct-marl", "prior_threshold"),
     ("dct-marl", "exploration_std")],
)
def test_a_field_the_method_does_not_use_is_refused_naming_the_method(name, field):
    with pytest.raises(RecipeError, match=f"algo.{field}: {name} does not use this field"):
        recipe_from_dict({"name": "x", "algo": {"name": name, field: 1}})


@pytest.mark.parametrize(
    ("section", "new"),
    [({"reward": {"collision_penalty": 5.0}}, "train.crash_reward"),
     ({"channel": {"cv2x": {"background_per_km": 75}}}, "sim.background.per_km"),
     ({"sim": {"sumo": {"background_lanes": 3}}}, "sim.background.lanes")],
)
def test_a_moved_knob_names_its_one_replacement(section, new):
    with pytest.raises(RecipeError, match=new):
        recipe_from_dict({"name": "x", "algo": {"name": "acc"}, **section})


def test_background_driven_by_sumo_needs_the_sumo_backend():
    with pytest.raises(RecipeError, match="in_sumo"):
        recipe_from_dict({"name": "x", "algo": {"name": "acc"}, "sim": {"background": {"in_sumo": True}}})


def test_a_stored_resolved_recipe_of_an_older_dct_loads_with_its_old_behaviour(tmp_path):
    old = {"name": "x", "reward": {"collision_penalty": 0.0}, "sim": {"backend": "numpy", "sumo": {
        "background_per_km": 0.0, "background_lanes": 2, "background_speed_mps": 8.0}},
        "channel": {"model": "cv2x", "cv2x": {"background_per_km": 75.0, "background_lanes": 2,
                                                "background_speed_mps": 8.0}},
        "algo": {"name": "dec-marl", "hidden": 64, "keys": 2, "gumbel_tau": 1.0, "prior_threshold": 0.5}}
    (tmp_path / "resolved.yaml").write_text(yaml.safe_dump(old))
    r = load_recipe(tmp_path / "resolved.yaml")
    assert r.sim.background.per_km == 75.0 and not r.sim.background.in_sumo and r.algo.hidden == 64
    # SUMO drove the background when its own density was set
    sumo = {**old, "sim": {"backend": "sumo", "sumo": {"background_per_km": 20.0, "background_lanes": 3}}}
    assert upgrade_stored(sumo)["sim"]["background"] == {"per_km": 20.0, "lanes": 3, "in_sumo": True}
    # a user's recipe with the same fields is refused
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump(old))
    with pytest.raises(RecipeError, match="dec-marl does not use this field"):
        load_recipe(tmp_path / "mine.yaml")
