"""MCAP recorder: JSON messages with JSON Schemas, zstd chunks, written as <path>.partial until closed."""

from __future__ import annotations

import os
import time
from pathlib import Path
from types import TracebackType

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer

from dct import __version__
from dct.errors import DctError
from dct.record.foxglove_schemas import FOXGLOVE_SCHEMAS
from dct.record.messages import episode_message, train_update_message
from dct.record.scene import ScenePainter
from dct.record.schemas import (
    NO_SAMPLE_MS,
    PREDECESSOR_VECTORS,
    SCHEMA_VERSION,
    STATE_VECTORS,
    STEP_TOPICS,
    TOPICS,
    StepArrays,
    json_schemas,
    schema_name,
)

_NUMPY = orjson.OPT_SERIALIZE_NUMPY
# /platoon/state's float vectors, kept to 6 decimals (delays 3, SINR 2) as messages.step_messages does.
_STATE_FIELDS = (*STATE_VECTORS, *PREDECESSOR_VECTORS)
_N_FULL = len(STATE_VECTORS)


def _round(values: np.ndarray, decimals: int) -> np.ndarray:
    """np.round(values, decimals) in float64, which numpy computes exactly as rint(x * 10^d) / 10^d;
    spelled out because np.round's dispatch costs as much as the arithmetic at these sizes."""
    scale = 10.0**decimals
    return np.rint(values * scale) / scale


def _rows_by_env(fields: dict[str, np.ndarray]) -> list[orjson.Fragment]:
    """Each env's `rows`, [{"f1":[...],"f2":[...]}, ...], from (E, R, S) arrays per field, as the JSON
    step_messages makes: one orjson call per field for all envs, then cut at the brackets (numbers
    hold none) and filled into a row template, several times faster than a dict per row."""
    n_envs, n_rows = next(iter(fields.values())).shape[:2]
    template = b"{" + b",".join(b'"%s":[%%b]' % name.encode() for name in fields) + b"}"
    columns = [
        orjson.dumps(a, option=_NUMPY)[3:-3].replace(b"]],[[", b"],[").split(b"],[") for a in fields.values()
    ]
    rows = [template % parts for parts in zip(*columns, strict=True)]
    return [orjson.Fragment(b"[" + b",".join(rows[e * n_rows : (e + 1) * n_rows]) + b"]") for e in range(n_envs)]


def _by_receiver(a: np.ndarray, dtype) -> np.ndarray:
    """(E, sender, receiver) -> C-contiguous (E, receiver, sender): row r of env e is a[e, :, r]
    (orjson serialises C-contiguous arrays only)."""
    return np.ascontiguousarray(np.swapaxes(a, 1, 2), dtype=dtype)


def partial_path(path: Path) -> Path:
    """Where a log is written until it is finished: log.mcap -> log.mcap.partial."""
    return path.with_name(path.name + ".partial")


class _DirectFile:
    """An unbuffered binary file: every record the MCAP writer emits reaches the OS at once,
    so a killed process loses at most the chunk it was still filling."""

    def __init__(self, path: Path):
        # "xb": never clobber a log another recorder (or a crashed run) left behind
        self._raw = open(path, "xb", buffering=0)  # noqa: SIM115 (closed in close())
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = self._raw.write(view)
            view = view[n:]
            self._pos += n
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        os.fsync(self._raw.fileno())
        self._raw.close()


def _metadata_value(value: object) -> str:
    return value if isinstance(value, str) else orjson.dumps(value, default=str).decode()


def encode_step(arrays: StepArrays) -> list[tuple[str, bytes]]:
    """The four STEP_TOPICS messages of every active env as (topic, JSON bytes), env by env.

    Byte-for-byte the JSON of `messages.step_messages` (the readable reference; a test holds them
    equal), but rounded once over the stacked (E, ...) arrays and serialised by orjson straight from
    numpy views: several times faster than building nested lists per env.
    """
    n_envs = arrays.episode.shape[0]
    # one rounding over all state fields at once: numpy's per-call overhead dominates at small E
    state = np.array([getattr(arrays, name) for name in _STATE_FIELDS], dtype=np.float64)
    undefined = np.isnan(state[_N_FULL:]).all(axis=0)  # (E, N): no predecessor
    state[_N_FULL:, undefined] = 0.0
    state = _round(state, 6)
    has_predecessor = ~undefined
    t_s = [round(t, 6) for t in arrays.t_s.astype(np.float64).tolist()]  # Python's round, as step_messages
    delay_ms = _round(_by_receiver(arrays.delay_ms, np.float64), 3)
    delay_ms[np.isnan(delay_ms)] = NO_SAMPLE_MS
    sinr_db = has_sinr = None
    if arrays.sinr_db is not None:
        sinr_db = _round(_by_receiver(arrays.sinr_db, np.float64), 2)
        has_sinr = np.isfinite(sinr_db)
        sinr_db[~has_sinr] = 0.0
    delay_rows = _rows_by_env({"delay_ms": delay_ms})
    drop_fields = {"dropped": _by_receiver(arrays.dropped, bool)}
    if sinr_db is not None:
        drop_fields |= {"sinr_db": sinr_db, "has_sinr": has_sinr}
    drop_rows = _rows_by_env(drop_fields)
    adjacency = np.asarray(arrays.adjacency, dtype=np.int64)
    env_of_edge, senders, receivers = np.nonzero(adjacency)
    edge_cuts = np.searchsorted(env_of_edge, np.arange(n_envs + 1)).tolist()
    edge_texts = [b'{"sender":%d,"receiver":%d}' % sr for sr in zip(senders.tolist(), receivers.tolist(), strict=True)]
    adjacency_rows = _rows_by_env({"adjacency": _by_receiver(adjacency, np.int64)})
    episode, step = arrays.episode.tolist(), arrays.step.tolist()
    collided = arrays.collided.astype(bool).tolist()
    safety = None
    if arrays.safety_delta_mps2 is not None:
        safety = np.where(undefined, 0.0, arrays.safety_delta_mps2.astype(np.float64))
        safety = _round(safety, 6)
    active = range(n_envs) if arrays.active is None else np.flatnonzero(arrays.active).tolist()

    out: list[tuple[str, bytes]] = []
    for e in active:
        head = {"env": e, "episode": int(episode[e]), "step": int(step[e])}
        lo, hi = edge_cuts[e], edge_cuts[e + 1]
        edges = orjson.Fragment(b"[" + b",".join(edge_texts[lo:hi]) + b"]")
        state_msg = {**head, "t_s": t_s[e]}
        for k in range(_N_FULL):
            state_msg[_STATE_FIELDS[k]] = state[k, e]
        state_msg["has_predecessor"] = has_predecessor[e]
        for k in range(_N_FULL, len(_STATE_FIELDS)):
            state_msg[_STATE_FIELDS[k]] = state[k, e]
        state_msg["collided"] = collided[e]
        if safety is not None:
            state_msg["safety_delta_mps2"] = safety[e]
        out += [
            ("/platoon/state", orjson.dumps(state_msg, option=_NUMPY)),
            ("/comm/delay", orjson.dumps({**head, "rows": delay_rows[e]})),
            ("/comm/drop", orjson.dumps({**head, "rows": drop_rows[e]})),
            (
                "/comm/adjacency",
                orjson.dumps({**head, "rows": adjacency_rows[e], "edges": edges}),
            ),
        ]
    return out


class McapRecorder:
    """Writes one run segment: a `run` metadata record, a channel per topic of `schemas.TOPICS`
    (plus the 3D scene's when `scene` is given), messages and attachments; `close()` finishes the
    file and renames `<path>.partial` to `path`.

    Callers pass simulation times; every record is stamped `time_base_ns` (the run's wall-clock
    start) later, so the viewer's clock reads the date of the run. `chunk_size` (uncompressed bytes)
    bounds what an interrupted run loses: the chunk being filled.
    """

    def __init__(
        self,
        path: Path,
        metadata: dict[str, object],
        attachments: dict[str, bytes] | None = None,
        chunk_size: int = 1 << 20,
        *,
        time_base_ns: int = 0,
        scene: ScenePainter | None = None,
    ):
        self.path = Path(path)
        self.partial_path = partial_path(self.path)
        if self.path.exists():
            raise DctError(f"{self.path} already exists; a finished log is never overwritten")
        try:
            self._file = _DirectFile(self.partial_path)
        except FileExistsError:
            raise DctError(
                f"{self.partial_path} already exists (another recorder, or a crashed run)"
            ) from None
        except OSError as exc:
            raise DctError(f"cannot create {self.partial_path}: {exc.strerror}") from None
        self.time_base_ns = int(time_base_ns)
        self._scene = scene
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"dct/{__version__}")
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        for topic, schema in json_schemas().items():
            self._channels[topic] = self._new_channel(topic, schema_name(topic), schema)
        self._last_ns: dict[str, int] = {}
        self._closed = False
        self._writer.add_metadata("run", {str(k): _metadata_value(v) for k, v in metadata.items()})
        self._writer.add_metadata("log", {"schema_version": str(SCHEMA_VERSION), "time_base_ns": str(time_base_ns)})
        for name, data in (attachments or {}).items():
            self.attach(name, data, 0)

    def _new_channel(self, topic: str, name: str, schema: dict) -> int:
        if name not in self._schema_ids:
            self._schema_ids[name] = self._writer.register_schema(
                name=name, encoding="jsonschema", data=orjson.dumps(schema)
            )
        return self._writer.register_channel(topic=topic, message_encoding="json", schema_id=self._schema_ids[name])

    # ------------------------------------------------------------------ writing
    def _check_time(self, topic: str, log_time_ns: int) -> int:
        if self._closed:
            raise DctError(f"{self.path}: the recorder is closed")
        channel = self._channels.get(topic)
        if channel is None:
            raise DctError(f"unknown topic {topic!r}; known: {', '.join(TOPICS)}")
        last = self._last_ns.get(topic)
        if last is not None and log_time_ns < last:
            raise DctError(f"{topic}: log time went backwards ({log_time_ns} ns after {last} ns)")
        self._last_ns[topic] = log_time_ns
        return channel

    def write(self, topic: str, msg: dict, log_time_ns: int) -> None:
        """One message (a plain dict of the topic's v2 schema; /train/update and /train/episode also as
        the learner loop and evaluate build them) at simulation time `log_time_ns`."""
        channel = self._check_time(topic, log_time_ns)
        if topic == "/train/update":
            msg = train_update_message(msg)
        elif topic == "/train/episode":
            msg = episode_message(msg)
        self._writer.add_message(
            channel, self.time_base_ns + log_time_ns, orjson.dumps(msg, option=_NUMPY), time.time_ns()
        )

    def write_step(self, arrays: StepArrays, log_time_ns: int) -> None:
        """The four per-step messages of every active env of one vector-env step (and its 3D scene)."""
        channels = {topic: self._check_time(topic, log_time_ns) for topic in STEP_TOPICS}
        publish_ns = time.time_ns()
        stamp_ns = self.time_base_ns + log_time_ns
        add = self._writer.add_message
        for topic, data in encode_step(arrays):
            add(channels[topic], stamp_ns, data, publish_ns)
        if self._scene is not None:
            for topic, name, data in self._scene.encode(arrays, stamp_ns):
                channel = self._channels.get(topic)
                if channel is None:
                    channel = self._channels[topic] = self._new_channel(topic, name, FOXGLOVE_SCHEMAS[name])
                add(channel, stamp_ns, data, publish_ns)

    def attach(
        self, name: str, data: bytes, log_time_ns: int, media_type: str = "application/octet-stream"
    ) -> None:
        """An attachment (recipe.yaml, checkpoint-<step>.pt); a later one with the same name wins on reading."""
        if self._closed:
            raise DctError(f"{self.path}: the recorder is closed")
        self._writer.add_attachment(
            create_time=time.time_ns(), log_time=self.time_base_ns + log_time_ns, name=name, media_type=media_type, data=data
        )

    # ------------------------------------------------------------------ finishing
    def close(self) -> None:
        """Finish the MCAP (summary, footer) and rename it into place. Calling it again does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()
        os.replace(self.partial_path, self.path)

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        # Also on an exception (Ctrl-C included): a finished log is what an interrupted run must leave.
        self.close()


class NullRecorder:
    """Same face as McapRecorder, records nothing (benchmarks, runs with record.every_step false)."""

    path = None

    def write(self, topic: str, msg: dict, log_time_ns: int) -> None:
        pass

    def write_step(self, arrays: StepArrays, log_time_ns: int) -> None:
        pass

    def attach(
        self, name: str, data: bytes, log_time_ns: int, media_type: str = "application/octet-stream"
    ) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> NullRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        pass
