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

import operator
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


def _round(values: np.ndarray, decimals: int, out: np.ndarray | None = None) -> np.ndarray:
    """As the JSON writer rounds (writer._round): rint(x * 10^d) / 10^d in float64, into `out` (a new
    array when None; `values` itself may be it): three passes over the block, no temporaries."""
    scale = 10.0**decimals
    out = np.multiply(values, scale, out=out, dtype=np.float64)
    np.rint(out, out=out)
    return np.divide(out, scale, out=out)


def _flags(a: np.ndarray) -> np.ndarray:
    """A bool field as protobuf bools, 0 or 1: a bool array made by a compiled kernel or a view may hold
    other nonzero bytes, which numpy copies as they are but a protobuf decoder reads as 1."""
    return (a != 0).view(np.uint8)


def _rounded_times(t_s: np.ndarray) -> np.ndarray:
    """(S, R) times rounded by Python's round to 6 decimals, as the JSON's t_s; once per step when the
    envs of each step share their time (the usual case), else once per distinct time."""
    first = t_s[:, :1]
    if (t_s == first).all():
        return np.repeat(np.array([round(t, 6) for t in first.ravel().tolist()], dtype="<f8")[:, None],
                         t_s.shape[1], axis=1)
    times, where = np.unique(t_s, return_inverse=True)
    return np.array([round(t, 6) for t in times.tolist()], dtype="<f8")[where].reshape(t_s.shape)


def _rounded_block(block: dict[str, np.ndarray | None], lo: int) -> dict[str, np.ndarray | None]:
    """The fields of envs lo.. of a stacked block (stack_steps: (S, E, ...)), rounded as the JSON topics
    round, (S, R, ...)."""
    # one copy and one rounding for the eight vectors together: numpy's per-call cost dominates here
    vectors = np.array([block[name][:, lo:] for name in _VECTORS], dtype=np.float64)  # (F, S, R, N)
    undefined = np.isnan(vectors[len(STATE_VECTORS):]).all(axis=0)  # no predecessor (the leader)
    _round(vectors, 6, out=vectors)
    out: dict[str, np.ndarray | None] = {name: vectors[k] for k, name in enumerate(_VECTORS)}
    out["env"] = np.broadcast_to(np.arange(lo, lo + vectors.shape[2], dtype="<u4"), vectors.shape[1:3])
    out["episode"], out["step"] = block["episode"][:, lo:].astype("<u4"), block["step"][:, lo:].astype("<u4")
    out["t_s"] = _rounded_times(block["t_s"][:, lo:].astype(np.float64))
    out["collided"] = _flags(block["collided"][:, lo:])
    out["delay_ms"] = _round(block["delay_ms"][:, lo:], 3)
    out["dropped"] = _flags(block["dropped"][:, lo:])
    out["adjacency"] = _flags(block["adjacency"][:, lo:])
    sinr = block["sinr_db"]
    out["sinr_db"] = None if sinr is None else _round(sinr[:, lo:], 2)
    out["safety_delta_mps2"] = None
    if block["safety_delta_mps2"] is not None:  # undefined where the predecessor fields are, as in the JSON
        safety = _round(block["safety_delta_mps2"][:, lo:], 6)
        out["safety_delta_mps2"] = np.where(undefined, np.nan, safety)
    return out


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


_STACKED = (
    "episode", "step", "t_s", *_VECTORS, "collided", "delay_ms", "dropped", "adjacency", "sinr_db", "safety_delta_mps2",
)


def stack_steps(steps: list[StepArrays]) -> dict[str, np.ndarray | None]:
    """Every logged field of a block of steps of one vector env, (S, E, ...): one np.concatenate per field
    (np.stack costs a Python call per step). The steps share their shapes and optional fields (None in
    the first step: None for the block). `active` is left out: its steps differ (None or a mask)."""
    columns = zip(*map(operator.attrgetter(*_STACKED), steps), strict=True)
    out: dict[str, np.ndarray | None] = {}
    for name, parts in zip(_STACKED, columns, strict=True):
        first = parts[0]
        out[name] = None if first is None else np.concatenate(parts).reshape(len(parts), *np.shape(first))
    return out


class StepBlock:
    """A block's steps as they come, stacked at once when the block is written (what stack_steps makes):
    one np.concatenate per field for the whole block. Copying each step into pre-allocated buffers
    instead cost one numpy assignment per field and step, more than the stacking at E = 1.

    The block holds the steps' arrays, not copies, until it is cleared: a caller hands it arrays it no
    longer writes (the env makes new ones every step; train and eval keep the same arrays for the
    episode's trace). A step fits when it has the first step's optional fields and each field's shape
    and dtype; `add` says whether it did (a step that does not fit starts a new block once this one is
    written)."""

    def __init__(self, first: StepArrays, capacity: int):
        self.capacity, self.shape = capacity, first.speed_mps.shape
        self._absent = [name for name in _STACKED if getattr(first, name) is None]
        self._present = [name for name in _STACKED if getattr(first, name) is not None]
        self._get = operator.attrgetter(*self._present)
        firsts = [np.asarray(a) for a in self._get(first)]
        self._dtypes = tuple(a.dtype for a in firsts)
        self._shapes = tuple(a.shape for a in firsts)
        self._steps: list[tuple] = []
        self.actives: list[np.ndarray | None] = []

    def __len__(self) -> int:
        return len(self.actives)

    def add(self, arrays: StepArrays) -> bool:
        if len(self.actives) == self.capacity or arrays.speed_mps.shape != self.shape:
            return False
        for name in self._absent:
            if getattr(arrays, name) is not None:
                return False
        parts = self._get(arrays)
        try:
            dtypes, shapes = tuple(map(_DTYPE, parts)), tuple(map(_SHAPE, parts))
        except AttributeError:  # an optional field the first step had (None), or a field given as a list
            if any(a is None for a in parts):
                return False
            parts = tuple(np.asarray(a) for a in parts)  # as numpy reads it
            dtypes, shapes = tuple(map(_DTYPE, parts)), tuple(map(_SHAPE, parts))
        if dtypes != self._dtypes or shapes != self._shapes:  # no silent cast: another dtype is another block
            return False
        self._steps.append(parts)
        self.actives.append(arrays.active)
        return True

    def stacked(self) -> dict[str, np.ndarray | None]:
        """The steps added so far as stack_steps stacks them, (S, E, ...) per field."""
        n = len(self._steps)
        out: dict[str, np.ndarray | None] = dict.fromkeys(self._absent)
        columns = zip(*self._steps, strict=True) if n else ([] for _ in self._present)
        for name, parts, shape, dtype in zip(self._present, columns, self._shapes, self._dtypes, strict=True):
            if not n or not shape:  # nothing yet, or a 0-d field (np.concatenate takes neither)
                out[name] = np.array(parts, dtype=dtype).reshape(n, *shape)
            else:
                out[name] = np.concatenate(parts).reshape(n, *shape)
        return {name: out[name] for name in _STACKED}

    def clear(self) -> None:
        self._steps = []
        self.actives = []


_DTYPE, _SHAPE = operator.attrgetter("dtype"), operator.attrgetter("shape")


def encode_batches(steps: list[StepArrays], lo: int) -> list[bytes | None]:
    """One /platoon/batch message per step of a block of steps of one vector env, holding its active
    envs from index `lo` on (None where a step has none)."""
    if lo >= steps[0].episode.shape[0]:
        return [None] * len(steps)
    return [None if m is None else bytes(m) for m in encode_block(stack_steps(steps), [a.active for a in steps], lo)]


def encode_block(
    block: dict[str, np.ndarray | None], actives: list[np.ndarray | None], lo: int
) -> list[memoryview | None]:
    """encode_batches of a stacked block (stack_steps) with each step's `active`, as views of one buffer
    (what the writer copies into its chunk)."""
    n_steps, n_envs, n_vehicles = block["speed_mps"].shape
    if lo >= n_envs:
        return [None] * n_steps
    rows = [None if r is None else np.asarray(r[lo:], dtype=bool) for r in actives]
    rows = [None if r is None or r.all() else r for r in rows]
    rounded = _rounded_block(block, lo)
    if all(r is None for r in rows):  # the usual case: every step holds every env
        layout, _ = _message_layout(rounded, n_vehicles)
        return [message.data for message in layout]
    out: list[memoryview | None] = []
    for k, r in enumerate(rows):
        if r is not None and not r.any():
            out.append(None)
            continue
        step = {name: None if a is None else (a[k : k + 1] if r is None else a[k : k + 1, r])
                for name, a in rounded.items()}
        out.append(_message_layout(step, n_vehicles)[0][0].data)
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
