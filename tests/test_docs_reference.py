"""The recipe reference is generated from the pydantic models when the site is built: a field added to a
recipe section, with its description, appears in the reference without any page being edited."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import yaml
from pydantic import Field

import dct.core.recipe
from dct.core.recipe import PlatoonConfig, Recipe

ROOT = Path(__file__).parents[1]
GENERATOR = ROOT / "docs" / "gen_recipe_ref.py"


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location("gen_recipe_ref", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _mkdocs_config():
    from mkdocs.config.defaults import MkDocsConfig

    config = MkDocsConfig()
    config.load_dict({"site_name": "dct", "docs_dir": str(ROOT / "docs"), "site_dir": str(ROOT / "site")})
    errors, _ = config.validate()
    assert not errors
    config.plugins._current_plugin = None  # what mkdocs sets while it runs the hooks
    return config


def _generated_page(gen) -> str:
    from mkdocs.structure.files import Files

    files = gen.on_files(Files([]), _mkdocs_config())
    (page,) = [f for f in files if f.src_uri == gen.PAGE]
    return page.content_string


class _PlatoonWithBrakeLights(PlatoonConfig):
    brake_light_delay_ms: float = Field(120.0, ge=0, description="time from a brake command to its light, ms")


class _RecipeWithBrakeLights(Recipe):
    platoon: _PlatoonWithBrakeLights = Field(default_factory=_PlatoonWithBrakeLights)


def test_a_new_field_with_a_description_appears_in_the_built_reference(gen, monkeypatch) -> None:
    before = _generated_page(gen)
    assert "brake_light_delay_ms" not in before
    monkeypatch.setattr(dct.core.recipe, "Recipe", _RecipeWithBrakeLights)  # as if the field were in dct/core/recipe.py
    after = _generated_page(gen)
    row = next(line for line in after.splitlines() if line.startswith("| `brake_light_delay_ms` |"))
    assert row == "| `brake_light_delay_ms` | float (≥ 0) | `120.0` | ms | time from a brake command to its light, ms |"
    platoon = after.split("{#platoon}", 1)[1].split("\n### ", 1)[0]
    assert row in platoon, "the field is listed in its own section's table"


def test_no_page_holds_the_field_list_and_the_site_generates_it() -> None:
    assert not (ROOT / "docs" / "reference" / "recipe.md").exists()
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    assert "docs/gen_recipe_ref.py" in config["hooks"]
    reference = next(section["Reference"] for section in config["nav"] if isinstance(section, dict) and "Reference" in section)
    assert {"Recipe fields": "reference/recipe.md"} in reference


def _fields(schema: dict) -> set[str]:
    names = set(schema.get("properties", {}))
    for definition in schema.get("$defs", {}).values():
        names |= set(definition.get("properties", {}))
    return names


def test_every_field_of_every_section_has_a_row(gen) -> None:
    schema = gen.recipe_json_schema()
    page = gen.render(schema)
    missing = [name for name in _fields(schema) if f"| `{name}` |" not in page]
    assert missing == []


def test_defaults_come_from_the_section_a_field_sits_in(gen) -> None:
    # the abstract channel's loss defaults to Bernoulli 0.2, unlike a bare loss section ("none"), and a
    # list made by a default_factory shows its value
    page = gen.render(gen.recipe_json_schema())
    abstract_loss = page.split("{#channelabstractloss}", 1)[1].split("\n#", 1)[0]
    assert '| `kind` | one of `none`, `bernoulli`, `gilbert-elliott`, `outage` | `"bernoulli"` |' in abstract_loss
    impair_loss = page.split("{#channelimpairloss}", 1)[1].split("\n#", 1)[0]
    assert '| `kind` | one of `none`, `bernoulli`, `gilbert-elliott`, `outage` | `"none"` |' in impair_loss
    assert '| `profiles` | list[str] | `["i80_0400_veh2139"]` |' in page


@pytest.mark.parametrize(("name", "description", "unit"), [
    ("gap_m", "", "m"), ("accel_min_mps2", "", "m/s²"), ("max_age_ms", "", "ms"), ("tx_power_dbm", "", "dBm"),
    ("kp", "gain on the spacing error, 1/s^2", "1/s²"), ("hidden", "hidden units per layer", ""),
])
def test_units_come_from_the_name_or_the_description(gen, name: str, description: str, unit: str) -> None:
    assert gen.unit_of(name, description) == unit
