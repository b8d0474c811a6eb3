"""/platoon/batch: one protobuf message per vector-env step holding the step arrays of every logged env
the JSON step topics leave out (all but the watched ones), as packed little-endian arrays.

Why: at E = 42 four JSON messages per platoon and step cost more than the episode's simulation
(issue 35). Here a step of all platoons is one message whose arrays are the numpy buffers themselves
(a protobuf packed `repeated double` is the raw float64 bytes), so encoding is a few `tobytes` per
block of steps, and the file stays a plain MCAP with a schema every protobuf-aware viewer decodes.

Values are the JSON topics' values: rounded as those round (6 decimals, delays 3, SINR 2), so a
log reads the same whichever topics carry an env. Undefined values stay NaN (no masks, no sentinels).
Arrays are row-major over the message's rows (one row per env it holds, `env[row]` names it):
per-vehicle fields are (rows, N), matrices (rows, N, N) indexed [row][sender][receiver], as in memory.
The watched envs stay JSON because the shipped Foxglove layout's plots and tables read them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from dct.core.errors import LogCorrupt
from dct.core.step_arrays import StepArrays
from dct.record.messages import step_messages
from dct.record.schemas import PREDECESSOR_VECTORS, STATE_VECTORS, STEP_TOPICS

BATCH_TOPIC = "/platoon/batch"
BATCH_SCHEMA = "dct.v2.PlatoonBatch"
BATCH_ENCODING = "protobuf"

_VECTORS = (*STATE_VECTORS, *PREDECESSOR_VECTORS)
# field number -> (name, protobuf type, numpy dtype of its packed payload); the order fixes the wire layout
_FIELDS: dict[int, tuple[str, str, str]] = {
    1: ("n_vehicles", "uint32", ""),  # a varint, not packed
    2: ("env", "fixed32", "<u4"),
    3: ("episode", "fixed32", "<u4"),
    4: ("step", "fixed32", "<u4"),
    5: ("t_s", "double", "<f8"),
    **{6 + i: (name, "double", "<f8") for i, name in enumerate(_VECTORS)},
    14: ("collided", "bool", "u1"),
    15: ("delay_ms", "double", "<f8"),
    16: ("dropped", "bool", "u1"),
    17: ("adjacency", "bool", "u1"),
    18: ("sinr_db", "double", "<f8"),
    19: ("safety_delta_mps2", "double", "<f8"),
}
_NUMBER = {name: number for number, (name, _, _) in _FIELDS.items()}
_OPTIONAL = ("sinr_db", "safety_delta_mps2")  # absent: SINR not modelled / the safety layer off


@cache
def _varint(n: int) -> bytes:
    """A protobuf varint (cached: the same few lengths recur every step)."""
    out = bytearray()
    while True:
        low, n = n & 0x7F, n >> 7
        if n:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


@cache
def _key(number: int) -> bytes:
    return _varint(number << 3 | 2)  # wire type 2: length-delimited (a packed array)


@cache
def file_descriptor_set() -> bytes:
    """The schema record's data: a serialized FileDescriptorSet of dct.v2.PlatoonBatch (proto3, so every
    repeated scalar is packed, which is what the writer emits)."""
    from google.protobuf import descriptor_pb2

    T = descriptor_pb2.FieldDescriptorProto
    types = {"uint32": T.TYPE_UINT32, "fixed32": T.TYPE_FIXED32, "double": T.TYPE_DOUBLE, "bool": T.TYPE_BOOL}
    file = descriptor_pb2.FileDescriptorProto(name="dct/v2/platoon_batch.proto", package="dct.v2", syntax="proto3")
    message = file.message_type.add(name=BATCH_SCHEMA.rsplit(".", 1)[1])
    for number, (name, kind, _) in _FIELDS.items():
        label = T.LABEL_OPTIONAL if name == "n_vehicles" else T.LABEL_REPEATED
        message.field.add(name=name, number=number, type=types[kind], label=label, json_name=name)
    return descriptor_pb2.FileDescriptorSet(file=[file]).SerializeToString()


def _round(values: np.ndarray, decimals: int) -> np.ndarray:
    """As the JSON writer rounds (writer._round): rint(x * 10^d) / 10^d in float64."""
    scale = 10.0**decimals
    return np.rint(values * scale) / scale


def _rounded_block(steps: list[StepArrays], lo: int) -> dict[str, np.ndarray | None]:
    """The fields of envs lo.. stacked over the steps, (S, R, ...), rounded as the JSON topics round."""
    def stack(name: str, dtype, out: np.ndarray | None = None) -> np.ndarray:
        if out is None:
            out = np.empty((len(steps), *getattr(steps[0], name)[lo:].shape), dtype=dtype)
        for k, a in enumerate(steps):  # cheaper than np.stack's checks, and no copy for the env offset
            out[k] = getattr(a, name)[lo:]
        return out

    def flags(name: str) -> np.ndarray:
        """A bool field as protobuf bools, 0 or 1: a bool array made by a compiled kernel or a view may
        hold other nonzero bytes, which numpy copies as they are but a protobuf decoder reads as 1."""
        first = np.asarray(getattr(steps[0], name))
        if first.dtype != np.bool_:
            return (stack(name, np.float64) != 0).view(np.uint8)
        out = np.empty((len(steps), *first[lo:].shape), dtype=np.uint8)
        for k, a in enumerate(steps):
            out[k] = np.asarray(getattr(a, name))[lo:].view(np.uint8)
        return (out != 0).view(np.uint8)

    vectors = np.empty((len(_VECTORS), len(steps), *steps[0].speed_mps[lo:].shape))  # (F, S, R, N)
    for k, name in enumerate(_VECTORS):
        stack(name, np.float64, vectors[k])
    undefined = np.isnan(vectors[len(STATE_VECTORS):]).all(axis=0)  # no predecessor (the leader)
    vectors = _round(vectors, 6)
    block: dict[str, np.ndarray | None] = {name: vectors[k] for k, name in enumerate(_VECTORS)}
    block["env"] = np.broadcast_to(np.arange(lo, lo + vectors.shape[2], dtype="<u4"), vectors.shape[1:3])
    block["episode"], block["step"] = stack("episode", "<u4"), stack("step", "<u4")
    # Python's round, as the JSON's t_s; once per distinct time (the envs of a step mostly share theirs)
    times, where = np.unique(stack("t_s", np.float64), return_inverse=True)
    block["t_s"] = np.array([round(t, 6) for t in times.tolist()], dtype="<f8")[where].reshape(vectors.shape[1:3])
    block["collided"] = flags("collided")
    block["delay_ms"] = _round(stack("delay_ms", np.float64), 3)
    block["dropped"] = flags("dropped")
    block["adjacency"] = (stack("adjacency", np.int64) != 0).view(np.uint8)
    block["sinr_db"] = None if steps[0].sinr_db is None else _round(stack("sinr_db", np.float64), 2)
    block["safety_delta_mps2"] = None
    if steps[0].safety_delta_mps2 is not None:  # undefined where the predecessor fields are, as in the JSON
        block["safety_delta_mps2"] = np.where(undefined, np.nan, _round(stack("safety_delta_mps2", np.float64), 6))
    return block


def _message_layout(block: dict[str, np.ndarray | None], n_vehicles: int) -> tuple[np.ndarray, int]:
    """Every step's message of a block whose steps all hold the same rows, side by side: (S, bytes) uint8,
    row k the message of step k, filled field by field (a key and length prefix, then the array's bytes)."""
    # in field-number order, as a protobuf encoder writes them (a decoder re-encodes the same bytes)
    fields = [(name, block[name].reshape(block[name].shape[0], -1)) for name in _NUMBER if block.get(name) is not None]
    head = _varint(1 << 3) + _varint(n_vehicles)  # field 1, wire type 0
    prefixes = [_key(_NUMBER[name]) + _varint(a.shape[1] * a.itemsize) for name, a in fields]
    width = len(head) + sum(len(p) + a.shape[1] * a.itemsize for p, (_, a) in zip(prefixes, fields, strict=True))
    out = np.empty((fields[0][1].shape[0], width), dtype=np.uint8)
    out[:, : len(head)] = np.frombuffer(head, np.uint8)
    pos = len(head)
    for prefix, (_, a) in zip(prefixes, fields, strict=True):
        out[:, pos : pos + len(prefix)] = np.frombuffer(prefix, np.uint8)
        pos += len(prefix)
        n = a.shape[1] * a.itemsize
        out[:, pos : pos + n] = np.ascontiguousarray(a).view(np.uint8)
        pos += n
    return out, width


def encode_batches(steps: list[StepArrays], lo: int) -> list[bytes | None]:
    """One /platoon/batch message per step of a block of steps of one vector env, holding its active
    envs from index `lo` on (None where a step has none)."""
    n_envs = steps[0].episode.shape[0]
    if lo >= n_envs:
        return [None] * len(steps)
    rows = [None if a.active is None else np.asarray(a.active[lo:], dtype=bool) for a in steps]
    rows = [None if r is None or r.all() else r for r in rows]
    block = _rounded_block(steps, lo)
    n_vehicles = steps[0].speed_mps.shape[1]
    if all(r is None for r in rows):  # the usual case: every step holds every env
        layout, _ = _message_layout(block, n_vehicles)
        return [message.tobytes() for message in layout]
    out: list[bytes | None] = []
    for k, r in enumerate(rows):
        if r is not None and not r.any():
            out.append(None)
            continue
        step = {name: None if a is None else (a[k : k + 1] if r is None else a[k : k + 1, r]) for name, a in block.items()}
        out.append(_message_layout(step, n_vehicles)[0][0].tobytes())
    return out


@dataclass(frozen=True)
class Batch:
    """One decoded /platoon/batch message: `env` (rows,) names each row's env; `arrays` is a StepArrays
    over the rows (its `active` None), NaN where undefined."""

    env: np.ndarray
    arrays: StepArrays


def _read_varint(view: memoryview, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = view[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, pos
        shift += 7


def decode_batch(data: bytes | memoryview) -> Batch:
    """The arrays of one /platoon/batch message; LogCorrupt when it is not one."""
    view = memoryview(data).cast("B")
    found: dict[str, np.ndarray] = {}
    n_vehicles = 0
    pos, end = 0, len(view)
    try:
        while pos < end:
            key, pos = _read_varint(view, pos)
            number, wire = key >> 3, key & 7
            if wire == 0:
                value, pos = _read_varint(view, pos)
                if number == 1:
                    n_vehicles = value
            elif wire == 2:
                length, pos = _read_varint(view, pos)
                if pos + length > end:
                    raise LogCorrupt("a /platoon/batch field runs past the end of its message")
                field = _FIELDS.get(number)
                if field is not None and number != 1:
                    found[field[0]] = np.frombuffer(view[pos : pos + length], dtype=field[2])
                pos += length
            elif wire in (1, 5):
                pos += 8 if wire == 1 else 4
            else:
                raise LogCorrupt(f"/platoon/batch: unsupported protobuf wire type {wire}")
    except IndexError:
        raise LogCorrupt("a /platoon/batch message is cut short") from None
    return _batch(found, n_vehicles)


def _batch(found: dict[str, np.ndarray], n: int) -> Batch:
    env = found.get("env")
    if env is None or n <= 0:
        raise LogCorrupt("a /platoon/batch message lacks its env rows or vehicle count")
    rows = env.shape[0]
    shapes = {"per_row": (rows,), "vector": (rows, n), "matrix": (rows, n, n)}

    def get(name: str, shape: str, dtype=None) -> np.ndarray | None:
        a = found.get(name)
        if a is None:
            if name in _OPTIONAL:
                return None
            raise LogCorrupt(f"a /platoon/batch message lacks {name}")
        if a.size != np.prod(shapes[shape]):
            raise LogCorrupt(f"/platoon/batch {name}: {a.size} values, not {rows} rows of {n} vehicles")
        a = a.reshape(shapes[shape])
        return a if dtype is None else a.astype(dtype)

    arrays = StepArrays(
        episode=get("episode", "per_row", np.int64),
        step=get("step", "per_row", np.int64),
        t_s=get("t_s", "per_row"),
        **{name: get(name, "vector") for name in _VECTORS},
        collided=get("collided", "per_row", bool),
        delay_ms=get("delay_ms", "matrix"),
        dropped=get("dropped", "matrix", bool),
        adjacency=get("adjacency", "matrix", np.int8),
        sinr_db=get("sinr_db", "matrix"),
        safety_delta_mps2=get("safety_delta_mps2", "vector"),
    )
    return Batch(env=env.astype(np.int64), arrays=arrays)



def expand(batch: Batch, topics: frozenset[str] | set[str] | None = None) -> list[tuple[str, dict]]:
    """The batch's rows as the v2 JSON step messages (messages.step_messages) of `topics` (None: all
    four), env by env in STEP_TOPICS order, as the JSON topics would have held them."""
    wanted = [t for t in STEP_TOPICS if topics is None or t in topics]
    out: list[tuple[str, dict]] = []
    for row, env in enumerate(batch.env.tolist()):
        messages = step_messages(batch.arrays, row)
        for topic in wanted:
            msg = messages[topic]
            msg["env"] = env
            out.append((topic, msg))
    return out
