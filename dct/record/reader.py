"""Reading dct MCAP logs, finished or not: one sequential scan that stops at the first incomplete record;
messages come out in the v2 layout whatever version wrote them, /platoon/batch's rows as the v2 step
messages they stand for (unless /platoon/batch itself is asked for: then as decoded arrays)."""

from __future__ import annotations

import gc
import mmap
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import lz4.frame
import orjson
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Metadata, Schema

from dct.core.errors import LogCorrupt
from dct.record.batch import BATCH_SCHEMA, BATCH_TOPIC, decode_batch, expand
from dct.record.legacy import UPGRADES
from dct.record.protobuf import decoder as protobuf_decoder
from dct.record.schemas import STEP_TOPICS

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, body length
_MESSAGE_HEAD = struct.Struct("<HIQ")  # channel id, sequence, log time (publish time follows)
_MESSAGE_DATA_OFFSET = 2 + 4 + 8 + 8
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression string length
# What a damaged record can raise while it is parsed; any of them ends the scan like a truncation.
_DAMAGE = (
    McapError,
    struct.error,
    zstandard.ZstdError,
    RuntimeError,  # lz4.frame's error for a damaged frame
    UnicodeDecodeError,
    orjson.JSONDecodeError,
    ValueError,
)
_SEGMENT = re.compile(r"^log(?:-(\d{3,}))?\.mcap(?:\.partial)?$")


@dataclass(frozen=True)
class SegmentHealth:
    """How much of one log file could be read: a finished file is complete with nothing unread."""

    name: str
    complete: bool
    bytes_total: int
    bytes_unread: int
    note: str | None  # as LogData.recovered words it


@dataclass
class LogData:
    """Everything read from one log (or the merged segments of one run)."""

    messages: dict[str, list[tuple[int, dict]]] = field(default_factory=dict)  # topic -> [(log_time_ns, msg)]
    attachments: dict[str, bytes] = field(default_factory=dict)  # a later attachment of the same name wins
    attachment_created_ns: dict[str, int] = field(default_factory=dict)  # name -> wall clock when it was written
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    schemas: dict[str, dict] = field(default_factory=dict)  # topic -> JSON Schema
    schema_names: dict[str, str] = field(default_factory=dict)  # topic -> schema name as written
    # topic -> (schema encoding, schema bytes) of the topics not in JSON (the 3D scene's protobuf)
    binary_schemas: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    complete: bool = True
    recovered: str | None = None  # why and how much was recovered from an unfinished or damaged file
    bytes_unread: int = 0  # bytes after the last readable record, over all segments

    def topic(self, name: str) -> list[dict]:
        """The messages of one topic, without their log times."""
        return [msg for _, msg in self.messages.get(name, [])]


class _Scan:
    """State of one sequential pass over an MCAP file's bytes."""

    def __init__(self, path: Path, topics: Iterable[str] | None):
        self.path = path
        self.wanted = None if topics is None else set(topics)
        # /platoon/batch: its decoded arrays when asked for by name, else its rows as the step topics wanted
        self.raw_batch = self.wanted is not None and BATCH_TOPIC in self.wanted
        self.step_topics = None if self.wanted is None else frozenset(self.wanted & set(STEP_TOPICS))
        if self.step_topics:
            self.wanted.add(BATCH_TOPIC)
        self.batch_topics: set[str] = set()  # the topics of channels of the batch schema
        self.topic_of: dict[int, str] = {}  # channel id -> topic
        self.schema_by_id: dict[int, tuple[str, dict]] = {}
        self.binary_schema_by_id: dict[int, tuple[str, str, bytes]] = {}  # id -> (name, encoding, data)
        self.schemas: dict[str, dict] = {}
        self.schema_names: dict[str, str] = {}
        self.binary_schemas: dict[str, tuple[str, bytes]] = {}
        # topic -> message bytes -> dict, for channels not encoded in JSON; absent: orjson.loads
        self.decode: dict[str, Callable[[bytes | memoryview], dict]] = {}
        # topic -> how its messages become v2 (logs written before schema v2); absent: already v2
        self.upgrade: dict[str, Callable[[dict], dict]] = {}
        self.attachments: dict[str, bytes] = {}
        self.attachment_created_ns: dict[str, int] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.n_messages = 0
        self.n_chunks = 0
        self.complete = False
        self.stopped_at: int | None = None  # byte offset of the first incomplete or damaged record
        self.size = 0  # bytes in the file

    # -- the records that are not messages are rare: mcap's own parsers are fast enough for them
    def _schema(self, body: bytes | memoryview) -> None:
        schema = Schema.read(ReadDataStream(BytesIO(body)))
        if schema.encoding == "jsonschema":
            self.schema_by_id[schema.id] = (schema.name, orjson.loads(schema.data))
        else:
            self.binary_schema_by_id[schema.id] = (schema.name, schema.encoding, bytes(schema.data))

    def _channel(self, body: bytes | memoryview) -> None:
        channel = Channel.read(ReadDataStream(BytesIO(body)))
        self.topic_of[channel.id] = channel.topic
        if channel.schema_id in self.schema_by_id:
            name, schema = self.schema_by_id[channel.schema_id]
            self.schemas[channel.topic], self.schema_names[channel.topic] = schema, name
            if name in UPGRADES:
                self.upgrade[channel.topic] = UPGRADES[name]
        elif channel.schema_id in self.binary_schema_by_id:
            name, encoding, data = self.binary_schema_by_id[channel.schema_id]
            self.schema_names[channel.topic], self.binary_schemas[channel.topic] = name, (encoding, data)
            if name == BATCH_SCHEMA:
                self.batch_topics.add(channel.topic)
            elif channel.message_encoding == "protobuf" and (self.wanted is None or channel.topic in self.wanted):
                self.decode[channel.topic] = protobuf_decoder(name, data)

    def items(self, topic: str, log_time_ns: int, data: memoryview) -> list[tuple[str, int, object]]:
        """The messages one record stands for: itself, or a batch's decoded arrays or its rows' messages."""
        if topic not in self.batch_topics:
            return [(topic, log_time_ns, self.load(topic, data))]
        batch = decode_batch(data)
        if self.raw_batch:
            return [(topic, log_time_ns, batch)]
        return [(t, log_time_ns, msg) for t, msg in expand(batch, self.step_topics)]

    def load(self, topic: str, data: memoryview) -> dict:
        """One message of `topic` as a dict, in the v2 layout."""
        decode = self.decode.get(topic)
        if decode is not None:
            return decode(data)
        msg = orjson.loads(data)
        upgrade = self.upgrade.get(topic)
        return msg if upgrade is None else upgrade(msg)

    def _attachment(self, body: memoryview) -> None:
        (crc,) = struct.unpack_from("<I", body, len(body) - 4)
        if crc and crc != zlib.crc32(body[:-4]):  # 0: the writer did not compute one
            raise ValueError("attachment CRC mismatch")
        attachment = Attachment.read(ReadDataStream(BytesIO(body)))
        self.attachments[attachment.name] = attachment.data
        self.attachment_created_ns[attachment.name] = attachment.create_time

    def _metadata(self, body: memoryview) -> None:
        metadata = Metadata.read(ReadDataStream(BytesIO(body)))
        self.metadata[metadata.name] = metadata.metadata

    def _messages(self, records: bytes | memoryview) -> list[tuple[str, int, memoryview]]:
        """The wanted messages of a run of records (a chunk's content), parsed fully before any is used."""
        view = memoryview(records)
        out: list[tuple[str, int, memoryview]] = []
        pos, end, count = 0, len(view), 0
        while pos < end:
            opcode, length = _RECORD_HEAD.unpack_from(view, pos)
            body = view[pos + 9 : pos + 9 + length]
            if len(body) != length:
                raise ValueError("record runs past the end of its chunk")
            pos += 9 + length
            if opcode == Opcode.MESSAGE:
                channel_id, _, log_time_ns = _MESSAGE_HEAD.unpack_from(body)
                count += 1
                topic = self.topic_of[channel_id]
                if self.wanted is None or topic in self.wanted:
                    out.append((topic, log_time_ns, body[_MESSAGE_DATA_OFFSET:]))
            elif opcode == Opcode.SCHEMA:
                self._schema(body)
            elif opcode == Opcode.CHANNEL:
                self._channel(body)
        self.n_messages += count  # only once the whole run of records parsed
        return out

    def _chunk(self, body: memoryview) -> list[tuple[str, int, memoryview]]:
        _, _, size, crc, name_len = _CHUNK_HEAD.unpack_from(body)
        compression = bytes(body[32 : 32 + name_len]).decode()
        (data_len,) = struct.unpack_from("<Q", body, 32 + name_len)
        data = body[40 + name_len : 40 + name_len + data_len]
        if compression == "zstd":
            data = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "lz4":
            data = lz4.frame.decompress(data)
        elif compression:
            raise ValueError(f"unsupported chunk compression {compression!r}")
        if len(data) != size or (crc and zlib.crc32(data) != crc):
            raise ValueError("chunk CRC or size mismatch")
        messages = self._messages(data)
        self.n_chunks += 1
        return messages

    def batches(self, buf: bytes | mmap.mmap) -> Iterator[list[tuple[str, int, memoryview]]]:
        """(topic, log_time_ns, JSON bytes) of the wanted messages in file order, a chunk at a time."""
        view = memoryview(buf)
        if bytes(view[:8]) != MAGIC:
            raise LogCorrupt(f"{self.path} is not an MCAP file")
        pos, end = 8, len(view)
        while True:
            if pos + 9 > end:
                self.stopped_at = pos
                return
            opcode, length = _RECORD_HEAD.unpack_from(view, pos)
            if pos + 9 + length > end:
                self.stopped_at = pos
                return
            body = view[pos + 9 : pos + 9 + length]
            try:
                messages: list[tuple[str, int, memoryview]] = []
                if opcode == Opcode.CHUNK:
                    messages = self._chunk(body)
                elif opcode == Opcode.MESSAGE:
                    messages = self._messages(view[pos : pos + 9 + length])
                elif opcode == Opcode.SCHEMA:
                    self._schema(body)
                elif opcode == Opcode.CHANNEL:
                    self._channel(body)
                elif opcode == Opcode.ATTACHMENT:
                    self._attachment(body)
                elif opcode == Opcode.METADATA:
                    self._metadata(body)
                elif opcode == Opcode.FOOTER:
                    self.complete = bytes(view[pos + 9 + length : pos + 17 + length]) == MAGIC
                    if not self.complete:
                        self.stopped_at = pos
                    return
            except (KeyError, *_DAMAGE):
                self.stopped_at = pos
                return
            if messages:
                yield messages
            pos += 9 + length

    def health(self) -> SegmentHealth:
        unread = 0 if self.complete or self.stopped_at is None else max(0, self.size - self.stopped_at)
        return SegmentHealth(self.path.name, self.complete, self.size, unread, self.recovered())

    def recovered(self) -> str | None:
        if self.complete:
            return None
        name = self.path.name
        how = "unfinished" if name.endswith(".partial") else f"cut short or damaged at byte {self.stopped_at}"
        return f"{name} is {how}: recovered {self.n_messages} messages in {self.n_chunks} chunks"


def _open(path: Path) -> tuple[object, bytes | mmap.mmap]:
    try:
        handle = open(path, "rb")  # noqa: SIM115 (closed by the caller)
    except OSError as exc:
        raise LogCorrupt(f"cannot open {path}: {exc.strerror}") from None
    try:
        return handle, mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
    except ValueError:  # an empty file cannot be mapped
        return handle, b""


def _scan_file(scan: _Scan) -> Iterator[list[tuple[str, int, memoryview]]]:
    handle, buf = _open(scan.path)
    scan.size = len(buf)
    with handle:
        yield from scan.batches(buf)


@contextmanager
def _gc_paused() -> Iterator[None]:
    """Decoding builds millions of small containers; CPython's cyclic GC would rescan them all
    again and again (5x slower), and none of them can form a cycle."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def iter_messages(
    path: str | Path, topics: Iterable[str] | None = None, health: list[SegmentHealth] | None = None
) -> Iterator[tuple[str, int, dict]]:
    """Stream (topic, log_time_ns, message) of one log without holding it in memory; an unfinished
    or damaged file ends quietly at its last complete chunk. Once the stream is exhausted, the file's
    SegmentHealth (what was lost) is appended to `health` when given. A /platoon/batch message comes
    out as the step messages of its rows (for the step topics asked for), or, when `topics` names
    /platoon/batch, as one decoded batch.Batch."""
    scan = _Scan(Path(path), topics)
    batched = scan.batch_topics
    for batch in _scan_file(scan):
        for topic, log_time_ns, data in batch:
            if topic in batched:
                yield from scan.items(topic, log_time_ns, data)
            else:
                yield topic, log_time_ns, scan.load(topic, data)
    if health is not None:
        health.append(scan.health())


def read_log(path: str | Path, topics: Iterable[str] | None = None) -> LogData:
    """Read one log (finished, .partial or truncated). `topics` limits which messages are decoded.
    Raises LogCorrupt when the file is not an MCAP log or holds nothing readable."""
    scan = _Scan(Path(path), topics)
    messages: dict[str, list[tuple[int, dict]]] = {}
    with _gc_paused():
        for batch in _scan_file(scan):
            for topic, log_time_ns, data in batch:
                items = scan.items(topic, log_time_ns, data) if topic in scan.batch_topics else (
                    (topic, log_time_ns, scan.load(topic, data)),)
                for name, stamp_ns, msg in items:
                    if name not in messages:
                        messages[name] = []
                    messages[name].append((stamp_ns, msg))
    if not scan.complete and scan.n_messages == 0 and not scan.metadata and not scan.attachments:
        raise LogCorrupt(f"{scan.path}: nothing readable (it ends at byte {scan.stopped_at})")
    return LogData(
        messages=messages,
        attachments=scan.attachments,
        attachment_created_ns=scan.attachment_created_ns,
        metadata=scan.metadata,
        schemas=scan.schemas,
        schema_names=scan.schema_names,
        binary_schemas=scan.binary_schemas,
        complete=scan.complete,
        recovered=scan.recovered(),
        bytes_unread=scan.health().bytes_unread,
    )


def segment_number(path: str | Path) -> int | None:
    """0 for log.mcap, 1 for log-001.mcap ... (finished or .partial); None for any other name."""
    m = _SEGMENT.match(Path(path).name)
    return None if m is None else int(m.group(1) or 0)


def log_segments(run_dir: str | Path) -> list[Path]:
    """The log files of a run in order: log.mcap, log-001.mcap, log-002.mcap ..., each possibly .partial."""
    found = []
    for p in Path(run_dir).iterdir():
        number = segment_number(p)
        if number is not None and p.is_file():
            found.append((number, p.name.endswith(".partial"), p))
    return [p for *_, p in sorted(found)]


def read_run_logs(run_dir: str | Path, topics: Iterable[str] | None = None) -> LogData:
    """Every segment of a run merged in order (resumed training writes new segments; a crashed run
    leaves a trailing .partial). A segment that cannot be read at all is named in `recovered`;
    LogCorrupt only when no segment yields anything."""
    run_dir = Path(run_dir)
    segments = log_segments(run_dir) if run_dir.is_dir() else []
    if not segments:
        raise LogCorrupt(f"no log.mcap in {run_dir}")
    merged = LogData()
    notes: list[str] = []
    n_read = 0
    for seg in segments:
        try:
            part = read_log(seg, topics)
        except LogCorrupt as exc:
            notes.append(str(exc))
            merged.complete = False
            continue
        n_read += 1
        for topic, items in part.messages.items():
            merged.messages.setdefault(topic, []).extend(items)
        merged.attachments.update(part.attachments)
        merged.attachment_created_ns.update(part.attachment_created_ns)
        merged.metadata.update(part.metadata)
        merged.schemas.update(part.schemas)
        merged.schema_names.update(part.schema_names)
        merged.binary_schemas.update(part.binary_schemas)
        merged.complete &= part.complete
        merged.bytes_unread += part.bytes_unread
        if part.recovered:
            notes.append(part.recovered)
    if n_read == 0:
        raise LogCorrupt("; ".join(notes))
    merged.recovered = "; ".join(notes) or None
    return merged
