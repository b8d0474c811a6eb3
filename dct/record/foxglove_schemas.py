"""JSON Schemas of the official Foxglove message types dct writes (foxglove.SceneUpdate, foxglove.FrameTransforms).

Written for dct from the published Foxglove schema definitions (foxglove/foxglove-sdk, MIT licence;
npm @foxglove/schemas 2.1.0, `@foxglove/schemas/jsonschema`): the same names, field names, types and
enum values, restricted to the fields dct fills. Foxglove recognises the types by schema name, so a
subset is enough; `tests/js/check_log.mjs` (an optional dev check) compares them with the published ones.
"""

from __future__ import annotations


def _num() -> dict:
    return {"type": "number"}


def _obj(properties: dict, description: str = "") -> dict:
    return {
        "type": "object",
        **({"description": description} if description else {}),
        "properties": properties,
        "required": list(properties),
    }


def _xyz() -> dict:
    return _obj({"x": _num(), "y": _num(), "z": _num()})


_TIME = _obj({"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_QUATERNION = _obj({"x": _num(), "y": _num(), "z": _num(), "w": _num()})
_POSE = _obj({"position": _xyz(), "orientation": _QUATERNION})
_COLOR = _obj({"r": _num(), "g": _num(), "b": _num(), "a": _num()}, "RGBA, each 0..1")

_UNUSED_PRIMITIVES = ("arrows", "spheres", "cylinders", "triangles", "models")
CUBE = _obj({"pose": _POSE, "size": _xyz(), "color": _COLOR}, "A box (foxglove.CubePrimitive)")
LINE = _obj(
    {
        "type": {
            "oneOf": [
                {"title": "LINE_STRIP", "const": 0},
                {"title": "LINE_LOOP", "const": 1},
                {"title": "LINE_LIST", "const": 2},
            ]
        },
        "pose": _POSE,
        "thickness": _num(),
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": _xyz()},
        "color": _COLOR,
    },
    "Lines (foxglove.LinePrimitive)",
)
TEXT = _obj(
    {
        "pose": _POSE,
        "billboard": {"type": "boolean"},
        "font_size": _num(),
        "scale_invariant": {"type": "boolean"},
        "color": _COLOR,
        "text": {"type": "string"},
    },
    "A label (foxglove.TextPrimitive)",
)
ENTITY = _obj(
    {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _obj({"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0}}),
        "frame_locked": {"type": "boolean"},
        "metadata": {"type": "array", "items": _obj({"key": {"type": "string"}, "value": {"type": "string"}})},
        "cubes": {"type": "array", "items": CUBE},
        "lines": {"type": "array", "items": LINE},
        "texts": {"type": "array", "items": TEXT},
        # written empty (viewers expect every primitive list); their items only as far as dct knows them
        **{k: {"type": "array", "items": _obj({"pose": _POSE})} for k in _UNUSED_PRIMITIVES},
    },
    "foxglove.SceneEntity (the fields dct uses)",
)
SCENE_UPDATE = _obj(
    {
        "deletions": {
            "type": "array",
            "items": _obj(
                {
                    "timestamp": _TIME,
                    "type": {"oneOf": [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
                    "id": {"type": "string"},
                }
            ),
        },
        "entities": {"type": "array", "items": ENTITY},
    },
    "An update to the entities displayed in a 3D scene",
)
FRAME_TRANSFORM = _obj(
    {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _xyz(),
        "rotation": _QUATERNION,
    },
    "A transform between two reference frames",
)
FRAME_TRANSFORMS = _obj({"transforms": {"type": "array", "items": FRAME_TRANSFORM}}, "A list of transforms")

FOXGLOVE_SCHEMAS: dict[str, dict] = {
    "foxglove.SceneUpdate": SCENE_UPDATE,
    "foxglove.FrameTransforms": FRAME_TRANSFORMS,
}
