"""MCAP recorder: JSON messages with JSON Schemas (the watched envs' steps), every other env's steps
batched in /platoon/batch (protobuf), lz4 chunks, written as <path>.partial until closed."""

from __future__ import annotations

import collections
import itertools
import os
import struct
import time
import zlib
from pathlib import Path
from types import TracebackType

import lz4.frame
import numpy as np
import orjson
from mcap.opcode import Opcode
from mcap.records import ChunkIndex, MessageIndex
from mcap.writer import CompressionType, IndexType, Writer

from dct.core.errors import DctError
from dct.core.version import __version__
from dct.record.batch import (
    BATCH_ENCODING,
    BATCH_SCHEMA,
    BATCH_TOPIC,
    StepBlock,
    encode_block,
    file_descriptor_set,
    stack_steps,
)
from dct.record.messages import episode_message, train_update_message
from dct.record.scene import ENCODING as SCENE_ENCODING
from dct.record.scene import ScenePainter, published_schema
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


def _rows_by_env(fields: dict[str, np.ndarray]) -> list[bytes]:
    """Each env's `rows`, [{"f1":[...],"f2":[...]}, ...], from (E, R, S) arrays per field, as the JSON
    step_messages makes: one orjson call per field for all envs, then cut at the brackets (numbers
    hold none) and filled into a row template, several times faster than a dict per row."""
    n_envs, n_rows = next(iter(fields.values())).shape[:2]
    if len(fields) == 1:  # one field: the rows are the matrix's own rows, renamed by two bulk replaces
        ((name, a),) = fields.items()
        cell = b'{"%s":[' % name.encode()
        text = orjson.dumps(a, option=_NUMPY)[3:-3].replace(b"]],[[", b"|").replace(b"],[", b"]}," + cell)
        return [b"[" + cell + env + b"]}]" for env in text.split(b"|")]  # numbers and names hold no "|"
    template = b"{" + b",".join(b'"%s":[%%b]' % name.encode() for name in fields) + b"}"
    columns = [
        orjson.dumps(a, option=_NUMPY)[3:-3].replace(b"]],[[", b"],[").split(b"],[") for a in fields.values()
    ]
    rows = [template % parts for parts in zip(*columns, strict=True)]
    return [b"[" + b",".join(rows[e * n_rows : (e + 1) * n_rows]) + b"]" for e in range(n_envs)]


def _vectors(a: np.ndarray) -> list[bytes]:
    """(R, N) -> the JSON of each row's items without brackets, b"1.5,2.0", from one orjson call."""
    return orjson.dumps(a, option=_NUMPY)[2:-2].split(b"],[")


_HEAD = b'{"env":%d,"episode":%d,"step":%d,'
_STATE = (
    _HEAD + b'"t_s":%b,' + b"".join(b'"%s":[%%b],' % k.encode() for k in STATE_VECTORS) + b'"has_predecessor":[%b],'
    + b"".join(b'"%s":[%%b],' % k.encode() for k in PREDECESSOR_VECTORS) + b'"collided":%b}'
)
_STATE_SAFETY = _STATE[:-1] + b',"safety_delta_mps2":[%b]}'  # the safety layer's field, when it is on
_ROWS = _HEAD + b'"rows":%b}'
_ADJACENCY = _HEAD + b'"rows":%b,"edges":[%b]}'
_JSON_BOOL = (b"false", b"true")
def _adjacency_texts(adjacency: np.ndarray) -> tuple[list[bytes], list[bytes]]:
    """/comm/adjacency's `rows` and `edges` JSON of each (N, N) matrix of a block (R, N, N). A platoon
    keeps its partners for many steps, so each distinct matrix is written once and its texts repeated:
    formatting every edge of every row cost more than the rest of the topic."""
    adjacency = np.ascontiguousarray(adjacency)
    keys = adjacency.reshape(adjacency.shape[0], -1).view(np.dtype((np.void, adjacency[0].nbytes))).ravel().tolist()
    index: dict[bytes, int] = {}
    firsts: list[int] = []
    for r, key in enumerate(keys):
        if key not in index:
            index[key] = len(firsts)
            firsts.append(r)
    distinct = np.asarray(adjacency[firsts], dtype=np.int64)
    row_of_edge, senders, receivers = np.nonzero(distinct)
    edge_cuts = np.searchsorted(row_of_edge, np.arange(distinct.shape[0] + 1)).tolist()
    edge_texts = [b'{"sender":%d,"receiver":%d}' % sr for sr in zip(senders.tolist(), receivers.tolist(), strict=True)]
    edges = [b",".join(edge_texts[lo:hi]) for lo, hi in zip(edge_cuts[:-1], edge_cuts[1:], strict=True)]
    rows = _rows_by_env({"adjacency": _by_receiver(distinct, np.int64)})
    which = [index[key] for key in keys]
    return [rows[k] for k in which], [edges[k] for k in which]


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
    """The four STEP_TOPICS messages of every active env as (topic, JSON bytes), env by env."""
    return encode_steps([arrays])


def encode_steps(steps: list[StepArrays]) -> list[tuple[str, bytes]]:
    """encode_step of each step in turn, concatenated, for a block of steps of one vector env at once.

    Byte-for-byte the JSON of `messages.step_messages` (the readable reference; a test holds them
    equal), but rounded once over the stacked (steps x E, ...) arrays, serialised by one orjson call
    per field for the whole block and cut into per-message templates: numpy's and orjson's per-call
    overheads are paid once per block instead of once per message.
    """
    return encode_stacked(stack_steps(steps), [a.active for a in steps], steps[0].episode.shape[0])


def encode_stacked(
    stacked: dict[str, np.ndarray | None], actives: list[np.ndarray | None], n_envs: int
) -> list[tuple[str, bytes]]:
    """encode_steps of the first `n_envs` envs of a stacked block (batch.stack_steps) with each step's `active`."""
    n_steps, n_envs = len(actives), min(n_envs, stacked["episode"].shape[1])
    block = {k: None if v is None else v[:, :n_envs].reshape(n_steps * n_envs, *v.shape[2:]) for k, v in stacked.items()}
    # one rounding over all state fields at once: numpy's per-call overhead dominates at small E
    state = np.array([block[name] for name in _STATE_FIELDS], dtype=np.float64)  # (F, R, N)
    undefined = np.isnan(state[_N_FULL:]).all(axis=0)  # (R, N): no predecessor
    state[_N_FULL:, undefined] = 0.0
    state = _round(state, 6)
    vectors = [_vectors(state[k]) for k in range(len(_STATE_FIELDS))]
    has_predecessor = _vectors(~undefined)
    # Python's round, as step_messages; orjson writes Python floats as it writes numpy float64
    t_s = orjson.dumps([round(t, 6) for t in block["t_s"].astype(np.float64).tolist()])[1:-1].split(b",")
    delay_ms = _round(_by_receiver(block["delay_ms"], np.float64), 3)
    delay_ms[np.isnan(delay_ms)] = NO_SAMPLE_MS
    drop_fields = {"dropped": _by_receiver(block["dropped"], bool)}
    if block["sinr_db"] is not None:
        sinr_db = _round(_by_receiver(block["sinr_db"], np.float64), 2)
        has_sinr = np.isfinite(sinr_db)
        sinr_db[~has_sinr] = 0.0
        drop_fields |= {"sinr_db": sinr_db, "has_sinr": has_sinr}
    delay_rows, drop_rows = _rows_by_env({"delay_ms": delay_ms}), _rows_by_env(drop_fields)
    adjacency_rows, edges = _adjacency_texts(block["adjacency"])
    episode = [int(v) for v in block["episode"].tolist()]
    step = [int(v) for v in block["step"].tolist()]
    collided = block["collided"].astype(bool).tolist()
    extra, template = (), _STATE
    if block["safety_delta_mps2"] is not None:  # the leader's NaN becomes 0, as its predecessor fields
        safety = np.where(undefined, 0.0, block["safety_delta_mps2"].astype(np.float64))
        extra, template = (_vectors(_round(safety, 6)),), _STATE_SAFETY

    env_of_row = list(range(n_envs)) * n_steps
    heads = list(zip(env_of_row, episode, step, strict=True))
    state_msgs = [
        template % row for row in zip(
            env_of_row, episode, step, t_s, *vectors[:_N_FULL], has_predecessor, *vectors[_N_FULL:],
            [_JSON_BOOL[c] for c in collided], *extra, strict=True,
        )
    ]
    rows = range(len(heads))
    if any(active is not None for active in actives):
        rows = np.flatnonzero(np.concatenate([
            np.ones(n_envs, dtype=bool) if active is None else active[:n_envs] for active in actives
        ])).tolist()
    out: list[tuple[str, bytes]] = []
    for r in rows:
        out += [
            ("/platoon/state", state_msgs[r]),
            ("/comm/delay", _ROWS % (*heads[r], delay_rows[r])),
            ("/comm/drop", _ROWS % (*heads[r], drop_rows[r])),
            ("/comm/adjacency", _ADJACENCY % (*heads[r], adjacency_rows[r], edges[r])),
        ]
    return out


_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # MCAP Message record: opcode, length, channel, sequence, log, publish
_MESSAGE_OPCODE = Opcode.MESSAGE
# MCAP Chunk record up to its data: opcode, length, start, end, uncompressed size, CRC, "lz4", data length
_CHUNK_HEAD = struct.Struct("<BQQQQII3sQ")
_INDEX_HEAD = struct.Struct("<BQHI")  # MCAP MessageIndex record: opcode, length, channel, records' length
# lz4 at acceleration 8 with independent blocks: half the CPU of mcap's default lz4 frame on a
# 42-platoon episode's chunks for files 6 % larger; the float64 arrays of /platoon/batch barely
# compress, and lz4 spends most of its time looking for matches they do not hold (issue 35)
_LZ4_LEVEL = -8


def compress_chunk(data: bytes | memoryview) -> bytes:
    """A chunk's records as one lz4 frame, as a log's chunks are written (any lz4 frame reader reads it)."""
    return lz4.frame.compress(data, compression_level=_LZ4_LEVEL, block_linked=False)


class _MessageSink:
    """Writer.add_message for many messages in one call: the records, chunk boundaries, message indices
    and statistics mcap's Writer makes, packed with one struct call per message instead of mcap's seven,
    and each chunk finished here (compress_chunk, its CRC, written to the file from the chunk's own
    buffer, without mcap's four copies of it).

    Reaches into mcap.Writer's private chunk builder, statistics and summary lists (mcap 1.x); where they
    are not found it falls back to Writer.add_message (mcap's own lz4 level then). tests/test_record.py
    holds the files byte-identical to mcap's with compress_chunk.
    """

    _NAMES = ("chunk_builder", "statistics", "chunk_size", "chunk_indices", "stream", "flush", "index_types",
              "enable_crcs", "enable_data_crcs", "compression")

    def __init__(self, writer: Writer):
        self._writer = writer
        found = {n: getattr(writer, f"_Writer__{n}", None) for n in self._NAMES}
        chunk = found["chunk_builder"]
        self._packed = (
            None not in found.values() and hasattr(getattr(chunk, "record_writer", None), "_buffer")
            and found["index_types"] & IndexType.MESSAGE and found["compression"] == CompressionType.LZ4
            and not found["enable_data_crcs"]  # the data section's CRC would need every byte written
        )
        if self._packed:
            self._chunk, self._stats, self._limit = chunk, found["statistics"], found["chunk_size"]
            self._indices, self._stream, self._flush = found["chunk_indices"], found["stream"], found["flush"]
            self._crcs = found["enable_crcs"]

    def add(self, messages: list[tuple[int, int, bytes | memoryview, int]]) -> None:
        """(channel id, log time ns, data (bytes or a 1-byte-item view), publish time ns) in order."""
        w = self._writer
        if not self._packed:
            for channel, log_ns, data, publish_ns in messages:
                w.add_message(channel, log_ns, bytes(data), publish_ns)
            return
        stats, chunk, limit = self._stats, self._chunk, self._limit
        counts, indices, pack = stats.channel_message_counts, chunk.message_indices, _MESSAGE_HEAD.pack
        times = [m[1] for m in messages]
        if times:
            first, last = min(times), max(times)
            stats.message_start_time = first if stats.message_count == 0 else min(first, stats.message_start_time)
            stats.message_end_time = max(last, stats.message_end_time)
            stats.message_count += len(messages)
        k, n = 0, len(messages)
        while k < n:  # one pass per chunk: the messages up to the one that fills it, then the chunk's books
            buf = chunk.record_writer._buffer
            pos = buf.tell()
            first = k
            offsets, parts = [], []
            while k < n:
                channel, log_ns, data, publish_ns = messages[k]
                offsets.append(pos)
                size = len(data)
                # head and data apart: a batch's data is a view of the encoder's buffer, not copied here
                parts += (pack(_MESSAGE_OPCODE, 22 + size, channel, 0, log_ns, publish_ns), data)
                pos += 31 + size
                k += 1
                if pos > limit:
                    break
            buf.writelines(parts)
            segment = messages[first:k]
            times = [m[1] for m in segment]
            if chunk.num_messages == 0:
                chunk.message_start_time, chunk.message_end_time = min(times), max(times)
            else:
                chunk.message_start_time = min(chunk.message_start_time, *times)
                chunk.message_end_time = max(chunk.message_end_time, *times)
            chunk.num_messages += len(segment)
            for (channel, log_ns, _, _), offset in zip(segment, offsets, strict=True):
                index = indices.get(channel)
                if not index:
                    index = indices[channel] = MessageIndex(channel_id=channel, records=[])
                index.records.append((log_ns, offset))
            for channel, count in collections.Counter(m[0] for m in segment).items():
                counts[channel] += count
            if pos > limit:
                self.finish_chunk()

    def finish_chunk(self) -> None:
        """Write the chunk being filled (if it holds a message) and its message indices, as mcap's
        Writer finishes one, with compress_chunk."""
        if not self._packed or self._chunk.num_messages == 0:
            return
        chunk = self._chunk
        buf = chunk.record_writer._buffer
        with buf.getbuffer() as records:
            size = len(records)
            data = compress_chunk(records)
            crc = zlib.crc32(records) if self._crcs else 0
        self._flush()  # records mcap's Writer left in its own builder go first, as it writes them
        start = self._stream.tell()
        head = _CHUNK_HEAD.pack(Opcode.CHUNK, 43 + len(data), chunk.message_start_time, chunk.message_end_time,
                                size, crc, 3, b"lz4", len(data))
        self._stream.write(head)
        self._stream.write(data)
        offset, offsets, tables = self._stream.tell(), {}, []
        for channel, index in chunk.message_indices.items():
            pairs = index.records
            table = (_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + 16 * len(pairs), channel, 16 * len(pairs))
                     + struct.pack(f"<{2 * len(pairs)}Q", *itertools.chain.from_iterable(pairs)))
            offsets[channel] = offset
            offset += len(table)
            tables.append(table)
        tables = b"".join(tables)
        self._stream.write(tables)
        self._indices.append(ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=start, chunk_length=len(head) + len(data), message_index_offsets=offsets,
            message_index_length=len(tables), compression="lz4", compressed_size=len(data), uncompressed_size=size,
        ))
        self._stats.chunk_count += 1
        chunk.message_start_time = chunk.message_end_time = chunk.num_messages = 0
        chunk.message_indices.clear()
        buf.seek(0)
        buf.truncate()


class McapRecorder:
    """Writes one run segment: a `run` metadata record, a channel per topic of `schemas.TOPICS`
    (plus the 3D scene's when `scene` is given), messages and attachments; `close()` finishes the
    file and renames `<path>.partial` to `path`.

    The first `json_envs` envs of a step (the watched ones: the shipped Foxglove layout plots env 0)
    go to the four JSON step topics (encode_steps); the others, in one /platoon/batch message per
    step (batch.encode_block), which costs a fraction of theirs at large E (issue 35).

    Step messages are encoded in blocks of `block_steps` steps: write_step keeps the step's arrays in
    the block (batch.StepBlock, stacked when it is written), so the caller must not write into them
    afterwards (the env makes new arrays every step), and every other write, attachment and `close`
    first writes the pending block, so the file holds the records in the order they were given.

    Callers pass simulation times; every record is stamped `time_base_ns` (the run's wall-clock
    start) later, so the viewer's clock reads the date of the run. `chunk_size` (uncompressed bytes)
    bounds what an interrupted run loses: the chunk being filled (and the block of steps pending).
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
        block_steps: int = 100,
        json_envs: int = 1,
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
        # lz4, not zstd: zstd's default level compressed a 42-platoon step's arrays at a third of lz4's
        # speed, which alone cost more than the 10 % logging may add to such an episode (issue 35)
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.LZ4)
        self._writer.start(profile="", library=f"dct/{__version__}")
        self._sink = _MessageSink(self._writer)
        self._block_steps = max(1, int(block_steps))
        self._json_envs = max(0, int(json_envs))
        # (the step's env count or None, stamp ns, publish ns, None or a ready (channel, data)), in file
        # order; the steps' arrays are copied into _block as they come (written by _flush_steps)
        self._pending: list[tuple[int | None, int, int, tuple[int, bytes] | None]] = []
        self._block: StepBlock | None = None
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

    def _new_scene_channel(self, topic: str, name: str) -> int:
        """A channel of a foxglove.* type, with the schema foxglove-sdk publishes for it (protobuf)."""
        if name not in self._schema_ids:
            schema = published_schema(name)
            self._schema_ids[name] = self._writer.register_schema(
                name=schema.name, encoding=schema.encoding, data=bytes(schema.data)
            )
        return self._writer.register_channel(
            topic=topic, message_encoding=SCENE_ENCODING, schema_id=self._schema_ids[name]
        )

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
        self._flush_steps()
        if topic == "/train/update":
            msg = train_update_message(msg)
        elif topic == "/train/episode":
            msg = episode_message(msg)
        self._sink.add([(channel, self.time_base_ns + log_time_ns, orjson.dumps(msg, option=_NUMPY), time.time_ns())])

    def write_step(self, arrays: StepArrays, log_time_ns: int) -> None:
        """The four per-step messages of every active env of one vector-env step (and its 3D scene)."""
        if self._closed:
            raise DctError(f"{self.path}: the recorder is closed")
        last_ns = self._last_ns  # _check_time of each step topic (their channels always exist), inlined
        for topic in STEP_TOPICS:
            last = last_ns.get(topic)
            if last is not None and log_time_ns < last:
                raise DctError(f"{topic}: log time went backwards ({log_time_ns} ns after {last} ns)")
            last_ns[topic] = log_time_ns
        stamp_ns, publish_ns = self.time_base_ns + log_time_ns, time.time_ns()
        if self._block is None or not self._block.add(arrays):
            self._flush_steps()  # another vector env (or a full block): the pending steps first
            if self._block is None or not self._block.add(arrays):
                self._block = StepBlock(arrays, self._block_steps)
                if not self._block.add(arrays):
                    raise DctError("a step's arrays do not match their own shapes (StepArrays fields of one step)")
        self._pending.append((arrays.episode.shape[0], stamp_ns, publish_ns, None))
        if self._scene is not None:
            for topic, name, data in self._scene.encode(arrays, stamp_ns):
                channel = self._channels.get(topic)
                if channel is None:
                    self._flush_steps()  # a new channel's record follows the messages before it
                    channel = self._channels[topic] = self._new_scene_channel(topic, name)
                self._pending.append((None, stamp_ns, publish_ns, (channel, data)))
        if len(self._block) >= self._block_steps:
            self._flush_steps()

    def _flush_steps(self) -> None:
        """Encode and write the pending block: step entries and ready messages, in the order given."""
        if not self._pending:
            return
        pending, self._pending = self._pending, []
        block = self._block
        encoded: list = []
        batches: list = []
        if block is not None and len(block):
            stacked, actives = block.stacked(), block.actives
            if self._json_envs:
                encoded = encode_stacked(stacked, actives, self._json_envs)
            batches = encode_block(stacked, actives, self._json_envs)
            self._sink.add(self._records(pending, actives, iter(encoded), iter(batches)))
            block.clear()
        else:
            self._sink.add(self._records(pending, [], iter(()), iter(())))

    def _records(self, pending: list, actives: list, encoded, batches) -> list[tuple[int, int, bytes | memoryview, int]]:
        """The pending entries' messages as (channel, log ns, data, publish ns), in file order."""
        n_json, channels = self._json_envs, [self._channels[topic] for topic in STEP_TOPICS]
        steps = iter(actives)
        messages: list[tuple[int, int, bytes | memoryview, int]] = []
        for n_envs, stamp_ns, publish_ns, ready in pending:
            if n_envs is None:
                messages.append((ready[0], stamp_ns, ready[1], publish_ns))
                continue
            active = next(steps)
            envs = min(n_json, n_envs) if active is None else int(np.count_nonzero(active[:n_json]))
            for _ in range(envs):
                for channel in channels:  # encode_stacked yields STEP_TOPICS in order, env by env
                    messages.append((channel, stamp_ns, next(encoded)[1], publish_ns))
            batch = next(batches)
            if batch is not None:
                messages.append((self._batch_channel(), stamp_ns, batch, publish_ns))
        return messages

    def _batch_channel(self) -> int:
        """/platoon/batch's channel, registered when its first message is written (a log of watched
        envs only has none)."""
        channel = self._channels.get(BATCH_TOPIC)
        if channel is None:
            schema = self._writer.register_schema(
                name=BATCH_SCHEMA, encoding=BATCH_ENCODING, data=file_descriptor_set()
            )
            channel = self._channels[BATCH_TOPIC] = self._writer.register_channel(
                topic=BATCH_TOPIC, message_encoding=BATCH_ENCODING, schema_id=schema
            )
        return channel

    def attach(
        self, name: str, data: bytes, log_time_ns: int, media_type: str = "application/octet-stream"
    ) -> None:
        """An attachment (recipe.yaml, checkpoint-<step>.pt); a later one with the same name wins on reading."""
        if self._closed:
            raise DctError(f"{self.path}: the recorder is closed")
        self._flush_steps()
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
            try:
                self._flush_steps()
            finally:
                try:
                    self._sink.finish_chunk()  # the last chunk as the others (mcap's finish: its own lz4 level)
                finally:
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
