"""A log checked the way the Foxglove viewer reads it, independently of dct's own reader and writer.

- dct's own topics (JSON + JSON Schema): the schema obeys the viewer's JSON-Schema rules and every
  message validates against the schema of its channel.
- dct's own protobuf topic (/platoon/batch): every message decodes with the schema in the file and
  re-encodes to the same bytes (what a protobuf decoder sees is all there is).
- foxglove.* topics: the viewer ignores the schema in the file and uses the published definition of
  the name. That definition is foxglove-sdk's (`foxglove.messages.<Type>.get_schema()`, a protobuf
  FileDescriptorSet); every message, in either encoding, must validate against the JSON Schema this
  module derives from it (every field present and of its type, as the published JSON schemas state
  them), and a protobuf message must round-trip byte for byte through the published descriptor
  (nothing it does not know). On top: what the 3D panel needs to draw it (unit quaternions, per-point
  colours that match the points, frames that /tf publishes, stamps equal to the log time).
"""

from __future__ import annotations

import math
from collections import defaultdict
from functools import cache
from pathlib import Path

import jsonschema
import orjson
from foxglove import messages as fm
from google.protobuf.descriptor import FieldDescriptor
from mcap.reader import make_reader

from dct.record.foxglove_rules import violations
from dct.record.protobuf import message_class, to_dict

_TIME_TYPES = ("google.protobuf.Timestamp", "google.protobuf.Duration")
_INTEGER = {
    FieldDescriptor.TYPE_INT32, FieldDescriptor.TYPE_INT64, FieldDescriptor.TYPE_UINT32,
    FieldDescriptor.TYPE_UINT64, FieldDescriptor.TYPE_SINT32, FieldDescriptor.TYPE_SINT64,
    FieldDescriptor.TYPE_FIXED32, FieldDescriptor.TYPE_FIXED64, FieldDescriptor.TYPE_SFIXED32,
    FieldDescriptor.TYPE_SFIXED64,
}
_NUMBER = {FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT}


def _field_schema(field: FieldDescriptor) -> dict:
    if field.message_type is not None:
        return _message_schema(field.message_type)
    if field.enum_type is not None:
        return {"type": "integer", "enum": [v.number for v in field.enum_type.values]}
    if field.type in _INTEGER:
        return {"type": "integer"}
    if field.type in _NUMBER:
        return {"type": "number"}
    if field.type == FieldDescriptor.TYPE_BOOL:
        return {"type": "boolean"}
    return {"type": "string"}  # string, and bytes as base64


def _message_schema(descriptor) -> dict:
    if descriptor.full_name in _TIME_TYPES:
        nsec = {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        return {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": nsec},
                "required": ["sec", "nsec"], "additionalProperties": False}
    properties = {}
    for field in descriptor.fields:
        item = _field_schema(field)
        properties[field.name] = {"type": "array", "items": item} if field.is_repeated else item
    return {"type": "object", "properties": properties, "required": list(properties), "additionalProperties": False}


@cache
def published(name: str) -> tuple[fm.Schema, type, dict]:
    """foxglove-sdk's schema of `name`, its protobuf class and the JSON Schema derived from it."""
    schema = getattr(fm, name.removeprefix("foxglove.")).get_schema()
    cls = message_class(name, bytes(schema.data))
    return schema, cls, _message_schema(cls.DESCRIPTOR)


@cache
def own_protobuf(name: str, descriptor_set: bytes) -> tuple[type, dict]:
    """The protobuf class of one of dct's own protobuf schemas, and the JSON Schema derived from it."""
    cls = message_class(name, descriptor_set)
    return cls, _message_schema(cls.DESCRIPTOR)


def _quaternions(value, path: str):
    if isinstance(value, dict):
        if set(value) == {"x", "y", "z", "w"}:
            yield path, value
        for k, v in value.items():
            yield from _quaternions(v, f"{path}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _quaternions(v, f"{path}[{i}]")


def _drawable(name: str, msg: dict, log_time_ns: int, where: str) -> list[str]:
    """What the 3D panel needs beyond the types: see the module docstring."""
    out = []
    for path, q in _quaternions(msg, where):
        if abs(math.sqrt(sum(q[k] ** 2 for k in "xyzw")) - 1.0) > 1e-6:
            out.append(f"{path}: not a unit quaternion {q}")
    stamps = []
    if name == "foxglove.SceneUpdate":
        # .get: a message that lacks a field has been reported by the schema already
        for k, entity in enumerate(msg.get("entities", [])):
            stamps.append(entity.get("timestamp", {"sec": 0, "nsec": 0}))
            if not entity.get("frame_id"):
                out.append(f"{where}.entities[{k}]: no frame_id")
            for j, line in enumerate(entity.get("lines", [])):
                n, colors = len(line.get("points", [])), line.get("colors", [])
                if colors and len(colors) != n:
                    out.append(f"{where}.entities[{k}].lines[{j}]: {len(colors)} colours for {n} points")
                if any(not 0 <= i < n for i in line.get("indices", [])):
                    out.append(f"{where}.entities[{k}].lines[{j}]: an index past the points")
                if line.get("type") == 2 and n % 2:
                    out.append(f"{where}.entities[{k}].lines[{j}]: a LINE_LIST of an odd number of points")
    elif name == "foxglove.FrameTransforms":
        stamps = [t.get("timestamp", {"sec": 0, "nsec": 0}) for t in msg.get("transforms", [])]
    for stamp in stamps:
        if stamp["sec"] * 1_000_000_000 + stamp["nsec"] != log_time_ns:
            out.append(f"{where}: stamped {stamp}, logged at {log_time_ns} ns")
    return out


def log_problems(path: Path, max_per_topic: int = 3) -> tuple[dict[str, int], list[str]]:
    """(messages checked per topic, problems found: at most `max_per_topic` worded per topic, then a count)."""
    counts: dict[str, int] = defaultdict(int)
    found: dict[str, list[str]] = defaultdict(list)
    validators: dict[int, jsonschema.Draft202012Validator] = {}
    frames, scene_frames = {"world"}, set()
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            topic, name = channel.topic, schema.name
            counts[topic] += 1
            where = f"{topic}#{counts[topic]}"
            problems = found[topic]
            if name.startswith("foxglove."):
                sdk_schema, cls, json_schema = published(name)
                if channel.message_encoding == "protobuf":
                    if (schema.encoding, bytes(schema.data)) != (sdk_schema.encoding, bytes(sdk_schema.data)):
                        problems.append(f"{topic}: its schema is not foxglove-sdk's {name}")
                    decoded = cls.FromString(message.data)
                    if decoded.SerializeToString() != message.data:
                        problems.append(f"{where}: does not round-trip through the published {name}")
                    msg = to_dict(decoded)
                else:
                    msg = orjson.loads(message.data)
                key = id(json_schema)
            elif channel.message_encoding == "protobuf":  # dct's own (/platoon/batch): the file's schema
                cls, json_schema = own_protobuf(name, bytes(schema.data))
                decoded = cls.FromString(message.data)
                if decoded.SerializeToString() != message.data:
                    problems.append(f"{where}: does not round-trip through its schema {name}")
                msg, key = to_dict(decoded), id(json_schema)
            else:
                msg = orjson.loads(message.data)
                key = channel.schema_id
                if key not in validators:
                    json_schema = orjson.loads(schema.data)
                    problems += [f"{topic}: {v}" for v in violations(json_schema)]
            if key not in validators:
                validators[key] = jsonschema.Draft202012Validator(json_schema)
            problems += [f"{where}: {e.json_path}: {e.message[:160]}" for e in validators[key].iter_errors(msg)]
            if name.startswith("foxglove."):
                problems += _drawable(name, msg, message.log_time, where)
                if name == "foxglove.FrameTransforms":
                    frames |= {t.get("child_frame_id") for t in msg.get("transforms", [])}
                elif name == "foxglove.SceneUpdate":
                    scene_frames |= {e.get("frame_id") for e in msg.get("entities", [])}
    out = []
    for topic, problems in sorted(found.items()):
        out += problems[:max_per_topic] + ([f"{topic}: {len(problems) - max_per_topic} more"]
                                           if len(problems) > max_per_topic else [])
    out += [f"scene frame {f!r} is published by no /tf transform" for f in sorted(scene_frames - frames)]
    return dict(counts), out
