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
from dct.record.schemas import STEP_TOPICS, TOPICS, StepArrays, schema_name

_NUMPY = orjson.OPT_SERIALIZE_NUMPY
# The float fields of /platoon/state, kept to 6 decimals (delays 3, SINR 2) as schemas.step_messages does.
_STATE_FIELDS = (
    "position_m",
    "speed_mps",
    "accel_mps2",
    "command_mps2",
    "gap_m",
    "spacing_error_m",
    "speed_error_mps",
    "reward",
)
_STATE_INDEX = tuple(enumerate(_STATE_FIELDS))


def _round(values: np.ndarray, decimals: int) -> np.ndarray:
    """np.round(values, decimals) in float64, which numpy computes exactly as rint(x * 10^d) / 10^d;
    spelled out because np.round's dispatch costs as much as the arithmetic at these sizes."""
    scale = 10.0**decimals
    return np.rint(values * scale) / scale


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

    Byte-for-byte the JSON of `schemas.step_messages` (the readable reference; a test holds them
    equal), but rounded once over the stacked (E, ...) arrays and serialised by orjson straight from
    numpy views (NaN -> null): 2x (E=1) to 4x (E=16) faster than building nested lists per env.
    """
    n_envs = arrays.episode.shape[0]
    # one rounding over all state fields at once: numpy's per-call overhead dominates at small E
    state = _round(np.array([getattr(arrays, name) for name in _STATE_FIELDS], dtype=np.float64), 6)
    t_s = [round(t, 6) for t in arrays.t_s.astype(np.float64).tolist()]  # Python's round, as step_messages
    # orjson serialises C-contiguous arrays only
    delay_ms = _round(np.ascontiguousarray(arrays.delay_ms, dtype=np.float64), 3)
    sinr_db = (
        None if arrays.sinr_db is None else _round(np.ascontiguousarray(arrays.sinr_db, dtype=np.float64), 2)
    )
    dropped = np.ascontiguousarray(arrays.dropped, dtype=bool)
    adjacency = np.ascontiguousarray(arrays.adjacency, dtype=np.int64)
    env_of_edge, senders, receivers = np.nonzero(adjacency)
    edges = np.stack([senders, receivers], axis=1)
    edge_cuts = np.searchsorted(env_of_edge, np.arange(n_envs + 1)).tolist()
    episode, step = arrays.episode.tolist(), arrays.step.tolist()
    collided = arrays.collided.astype(bool).tolist()
    safety = None if arrays.safety_delta_mps2 is None else _round(arrays.safety_delta_mps2.astype(np.float64), 6)
    active = range(n_envs) if arrays.active is None else np.flatnonzero(arrays.active).tolist()

    out: list[tuple[str, bytes]] = []
    for e in active:
        head = {"env": e, "episode": int(episode[e]), "step": int(step[e])}
        drop = {**head, "dropped": dropped[e]}
        if sinr_db is not None:
            drop["sinr_db"] = sinr_db[e]
        out += [
            (
                "/platoon/state",
                orjson.dumps(
                    {
                        **head,
                        "t_s": t_s[e],
                        **{name: state[k, e] for k, name in _STATE_INDEX},
                        "collided": collided[e],
                        **({} if safety is None else {"safety_delta_mps2": safety[e]}),
                    },
                    option=_NUMPY,
                ),
            ),
            ("/comm/delay", orjson.dumps({**head, "delay_ms": delay_ms[e]}, option=_NUMPY)),
            ("/comm/drop", orjson.dumps(drop, option=_NUMPY)),
            (
                "/comm/adjacency",
                orjson.dumps(
                    {**head, "adjacency": adjacency[e], "edges": edges[edge_cuts[e] : edge_cuts[e + 1]]},
                    option=_NUMPY,
                ),
            ),
        ]
    return out


class McapRecorder:
    """Writes one run segment: a `run` metadata record, a channel per topic of `schemas.TOPICS`,
    messages and attachments; `close()` finishes the file and renames `<path>.partial` to `path`.

    `chunk_size` (uncompressed bytes) bounds what an interrupted run loses: the chunk being filled.
    """

    def __init__(
        self,
        path: Path,
        metadata: dict[str, object],
        attachments: dict[str, bytes] | None = None,
        chunk_size: int = 1 << 20,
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
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"dct/{__version__}")
        self._channels: dict[str, int] = {}
        for topic, model in TOPICS.items():
            schema_id = self._writer.register_schema(
                name=schema_name(model),
                encoding="jsonschema",
                data=orjson.dumps(model.model_json_schema()),
            )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id
            )
        self._last_ns: dict[str, int] = {}
        self._closed = False
        self._writer.add_metadata("run", {str(k): _metadata_value(v) for k, v in metadata.items()})
        for name, data in (attachments or {}).items():
            self.attach(name, data, 0)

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
        """One message (a plain dict matching the topic's schema) at simulation time `log_time_ns`."""
        channel = self._check_time(topic, log_time_ns)
        self._writer.add_message(channel, log_time_ns, orjson.dumps(msg, option=_NUMPY), time.time_ns())

    def write_step(self, arrays: StepArrays, log_time_ns: int) -> None:
        """The four per-step messages of every active env of one vector-env step."""
        channels = {topic: self._check_time(topic, log_time_ns) for topic in STEP_TOPICS}
        publish_ns = time.time_ns()
        add = self._writer.add_message
        for topic, data in encode_step(arrays):
            add(channels[topic], log_time_ns, data, publish_ns)

    def attach(
        self, name: str, data: bytes, log_time_ns: int, media_type: str = "application/octet-stream"
    ) -> None:
        """An attachment (recipe.yaml, checkpoint-<step>.pt); a later one with the same name wins on reading."""
        if self._closed:
            raise DctError(f"{self.path}: the recorder is closed")
        self._writer.add_attachment(
            create_time=time.time_ns(), log_time=log_time_ns, name=name, media_type=media_type, data=data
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
