"""The recipe reference page, generated from the recipe's pydantic models through their JSON Schema.

mkdocs runs this file as a hook (mkdocs.yml `hooks:`): `on_files` adds `reference/recipe.md` to the site,
rendered from `dct.core.recipe.Recipe` at build time. No page holds the field list, so a field added to a
recipe section, with its `description`, appears in the reference on the next `make docs`.

`python docs/gen_recipe_ref.py` prints the page (what the site shows) without building the site.
"""

from __future__ import annotations

import json
import re
from typing import Any

from pydantic.json_schema import GenerateJsonSchema, NoDefault

PAGE = "reference/recipe.md"

# unit by field-name suffix (the house rule: names carry units), longest suffix first
_SUFFIX_UNITS = (
    ("_mps2", "m/s²"), ("_mps", "m/s"), ("_dbm", "dBm"), ("_db", "dB"), ("_mhz", "MHz"), ("_ms", "ms"),
    ("_m", "m"), ("_s", "s"), ("_steps", "steps"), ("_updates", "updates"), ("_bytes", "bytes"),
    ("per_km", "1/km"),
)  # fmt: skip
# a unit a description ends with ("gain on the spacing error, 1/s^2") where the name carries none
_TRAILING_UNIT = re.compile(r",\s*(1/s\^2|1/s|rad/s|m/s\^2|m/s|ms|m|s|dB|dBm|MHz|bytes|transitions|env steps)\s*$")


class WithFactoryDefaults(GenerateJsonSchema):
    """JSON Schema whose defaults include those made by a `default_factory` (lists, nested sections)."""

    def get_default_value(self, schema: Any) -> Any:
        if "default_factory" in schema and not schema.get("default_factory_takes_data"):
            return schema["default_factory"]()
        return schema.get("default", NoDefault)


def recipe_json_schema(model: Any = None) -> dict:
    """The JSON Schema of `model` (default: `dct.core.recipe.Recipe`) with every default spelled out."""
    if model is None:
        from dct.core.recipe import Recipe

        model = Recipe
    return model.model_json_schema(schema_generator=WithFactoryDefaults)


def unit_of(name: str, description: str) -> str:
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    m = _TRAILING_UNIT.search(description)
    return m.group(1).replace("^2", "²") if m else ""


def _ref_name(prop: dict) -> str | None:
    ref = prop.get("$ref")
    return ref.rsplit("/", 1)[-1] if ref else None


def _bounds(p: dict) -> str:
    out = []
    for key, sign in (("minimum", "≥"), ("exclusiveMinimum", ">"), ("maximum", "≤"), ("exclusiveMaximum", "<")):
        if key in p:
            value = p[key]
            out.append(f"{sign} {value:g}" if isinstance(value, float) else f"{sign} {value}")
    return ", ".join(out)


def _type_of(p: dict, defs: dict) -> str:
    if "const" in p:
        return f"`{json.dumps(p['const'])}`"
    if "enum" in p:
        return "one of " + ", ".join(f"`{v}`" for v in p["enum"])
    if "anyOf" in p:
        kinds = [_type_of(a, defs) for a in p["anyOf"]]
        return " or ".join(kinds)
    if "oneOf" in p:
        mapping = p.get("discriminator", {}).get("mapping", {})
        names = list(mapping) or _union_names(p, defs)
        return "one of " + ", ".join(f"`{n}`" for n in names) + " (by `name`)"
    ref = _ref_name(p)
    if ref:
        return "section"
    t = p.get("type")
    base = {"number": "float", "integer": "int", "boolean": "bool", "string": "str", "null": "null"}.get(t, t or "any")
    if t == "array":
        if "prefixItems" in p:
            items = [_type_of(i, defs) for i in p["prefixItems"]]
            base = "[" + ", ".join(items) + "]"
        else:
            base = f"list[{_type_of(p.get('items', {}), defs)}]"
    if t == "string" and "pattern" in p:
        base += f" matching `{p['pattern']}`"
    bounds = _bounds(p)
    return f"{base} ({bounds})" if bounds else base


def _default_text(value: Any) -> str:
    if value is NoDefault:
        return "required"
    return f"`{json.dumps(value, ensure_ascii=False)}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _section_rows(props: dict, required: list[str], defaults: dict, defs: dict, path: str):
    """Markdown rows of one section and the nested sections to render after it: (rows, [(path, def, defaults)])."""
    rows, nested = [], []
    for name, p in props.items():
        full = f"{path}.{name}" if path else name
        description = p.get("description", "") or ("selects this method" if "const" in p else "")
        default = defaults.get(name, p.get("default", NoDefault)) if defaults else p.get("default", NoDefault)
        default_text = _default_text(default)  # "required" where the model has no default
        ref = _ref_name(p)
        optional_ref = next((_ref_name(a) for a in p.get("anyOf", []) if _ref_name(a)), None)
        kind = _type_of(p, defs)
        if "oneOf" in p and not path:
            description = description or "the method and its settings: one of the `algo` tables below"
            nested.append((full, None, None))  # the recipe's method union: one table per method
        elif "oneOf" in p:  # a controller inside a section (a residual's base): the classical algo tables
            links = [f"[`{n}`](#{_anchor('algo-' + n)})" for n in _union_names(p, defs)]
            kind = "one of " + ", ".join(links) + " (by `name`)"
        elif ref and "name" not in defs[ref].get("properties", {}):
            nested.append((full, ref, default if isinstance(default, dict) else {}))
            kind, default_text = f"section [`{full}`](#{_anchor(full)})", "see its table"
            description = description or defs[ref].get("description", "").split("\n")[0]
        elif ref:  # a method's own section (a fallback controller): documented with the algo tables
            kind = f"`{defs[ref]['properties']['name'].get('const', ref)}` section (see `algo`)"
        elif optional_ref:
            nested.append((full, optional_ref, {}))
            kind = f"section [`{full}`](#{_anchor(full)}) or null"
        rows.append(
            f"| `{name}` | {_cell(kind)} | {_cell(default_text)} | {unit_of(name, description)} | {_cell(description)} |"
        )
    return rows, nested


def _anchor(path: str) -> str:
    return re.sub(r"[^a-z0-9-]", "", path.lower().replace(".", "").replace(" ", "-"))


_HEADER = ["| field | type | default | unit | description |", "|---|---|---|---|---|"]


def _render_section(out: list[str], title: str, anchor: str, d: dict, defaults: dict, defs: dict, path: str,
                    level: int, seen: set[str] | None = None) -> None:
    seen = set() if seen is None else seen
    seen.add(anchor)
    out += ["", f"{'#' * level} `{title}` {{#{anchor}}}", ""]
    doc = d.get("description", "")
    if doc:
        out += [" ".join(doc.split()), ""]
    rows, nested = _section_rows(d.get("properties", {}), d.get("required", []), defaults, defs, path)
    out += _HEADER + rows
    for sub_path, ref, sub_defaults in nested:
        if ref is None:
            _render_union(out, sub_path, d["properties"][sub_path.rsplit(".", 1)[-1]], defs, level + 1, seen)
        elif _anchor(sub_path) not in seen:
            _render_section(out, sub_path, _anchor(sub_path), defs[ref], sub_defaults, defs, sub_path, level + 1,
                            seen)


def _union_names(p: dict, defs: dict) -> list[str]:
    """The choices of a discriminated union, in the models' own order (the method registry's); a choice whose
    name is free (an outside controller, dct/controllers/plugin.py) is `plugin`."""
    return [defs[_ref_name(o)]["properties"]["name"].get("const", "plugin") for o in p["oneOf"]]


def _render_union(out: list[str], path: str, p: dict, defs: dict, level: int, seen: set[str]) -> None:
    for name, option in zip(_union_names(p, defs), p["oneOf"], strict=True):
        d = defs[_ref_name(option)]
        _render_section(out, f"{path}: {name}", _anchor(f"{path}-{name}"), d, {}, defs, path, level, seen)


def render(schema: dict) -> str:
    """The reference page (Markdown) of a recipe JSON Schema: one table per section, fields in order."""
    defs = schema.get("$defs", {})
    out = [
        "# Recipe fields",
        "",
        "Generated from the recipe's pydantic models (`dct recipe schema` prints the same JSON Schema) each",
        "time the site is built: every field with its type and bounds, its default, its unit and its",
        "description. A recipe is one YAML file; `--set a.b=value` sets one field on the command line;",
        "unknown keys, duplicate keys and wrong types are errors naming the field path.",
    ]
    top = {k: v for k, v in schema.items() if k != "$defs"}
    _render_section(out, "recipe", "recipe", top, {}, defs, "", 2)
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- mkdocs hook
def on_files(files, config):
    """Add the generated page to the site (mkdocs >= 1.6: a file with content, no file on disk)."""
    from mkdocs.structure.files import File

    files.append(File.generated(config, PAGE, content=render(recipe_json_schema())))
    return files


if __name__ == "__main__":
    print(render(recipe_json_schema()), end="")
