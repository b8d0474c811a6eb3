"""Reading protobuf-encoded MCAP channels (the 3D scene's foxglove.* topics) as plain dicts.

A channel's schema record holds a serialized FileDescriptorSet (what foxglove-sdk publishes); the
decoder is built from it alone, so a log reads the same whatever version of the sdk is installed.
Messages come out as the JSON encoding of the same types would hold them: every field present (the
defaults a protobuf encoder leaves out included), enums as integers, google.protobuf.Timestamp and
Duration as {"sec", "nsec"}, bytes as base64.
"""

from __future__ import annotations

import base64
from collections.abc import Callable

from dct.core.errors import LogCorrupt

_TIME_TYPES = ("google.protobuf.Timestamp", "google.protobuf.Duration")


def message_class(name: str, descriptor_set: bytes):
    """The protobuf message class of type `name` described by a serialized FileDescriptorSet."""
    try:
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    except ImportError:  # pragma: no cover - protobuf is a dependency; kept for a clear message
        raise LogCorrupt("reading protobuf topics needs the protobuf package (pip install protobuf)") from None
    files = descriptor_pb2.FileDescriptorSet.FromString(bytes(descriptor_set)).file
    pool = descriptor_pool.DescriptorPool()
    for file in files:  # a FileDescriptorSet lists every file after the files it imports
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def _value(field, value):
    if field.message_type is not None:
        return to_dict(value)
    if field.enum_type is not None:
        return int(value)
    if field.type == field.TYPE_BYTES:
        return base64.b64encode(value).decode()
    return value


def to_dict(message) -> dict:
    """Every field of a protobuf message as plain Python values (see the module docstring)."""
    if message.DESCRIPTOR.full_name in _TIME_TYPES:
        return {"sec": message.seconds, "nsec": message.nanos}
    out = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        out[field.name] = [_value(field, v) for v in value] if field.is_repeated else _value(field, value)
    return out


def decoder(name: str, descriptor_set: bytes) -> Callable[[bytes | memoryview], dict]:
    """bytes of one message of type `name` -> its dict (to_dict)."""
    cls = message_class(name, descriptor_set)
    return lambda data: to_dict(cls.FromString(bytes(data)))
