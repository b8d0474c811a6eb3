"""The JSON-Schema rules Foxglove / Lichtblick apply when they build message definitions, as a checker.

Written from the rules as issue 13 states them (the viewers' parseJsonSchema walk): the root and every
nested object has "type": "object" and "properties"; every field has one string `type` among
boolean/string/number/integer/object/array, or is a oneOf of numeric consts (an enum); array items are
a primitive or an object (no arrays of arrays, no unions, no null).
"""

from __future__ import annotations

PRIMITIVES = {"boolean", "string", "number", "integer"}
FIELD_TYPES = PRIMITIVES | {"object", "array"}


def _is_numeric_enum(field: dict) -> bool:
    options = field.get("oneOf")
    return (
        "type" not in field
        and isinstance(options, list)
        and bool(options)
        and all(isinstance(o, dict) and isinstance(o.get("const"), int | float) for o in options)
    )


def _object(schema: object, path: str, out: list[str]) -> None:
    if not isinstance(schema, dict) or schema.get("type") != "object":
        out.append(f"{path}: not an object with \"type\": \"object\"")
        return
    properties = schema.get("properties")
    if not isinstance(properties, dict):
        out.append(f"{path}: object without properties")
        return
    for name, field in properties.items():
        _field(field, f"{path}.{name}", out)


def _field(field: object, path: str, out: list[str]) -> None:
    if isinstance(field, dict) and _is_numeric_enum(field):
        return
    kind = field.get("type") if isinstance(field, dict) else None
    if not isinstance(kind, str) or kind not in FIELD_TYPES:
        out.append(f"{path}: needs one string type among {sorted(FIELD_TYPES)} (got {kind!r})")
        return
    if kind == "object":
        _object(field, path, out)
    elif kind == "array":
        items = field.get("items")
        item_kind = items.get("type") if isinstance(items, dict) else None
        if isinstance(items, dict) and _is_numeric_enum(items):
            return
        if item_kind == "object":
            _object(items, f"{path}[]", out)
        elif not (isinstance(item_kind, str) and item_kind in PRIMITIVES):
            out.append(f"{path}[]: array items must be a primitive or an object (got {item_kind!r})")


def violations(schema: dict) -> list[str]:
    """Every place where `schema` breaks the rules (empty: the viewer can build its definitions)."""
    out: list[str] = []
    _object(schema, "$", out)
    return out
