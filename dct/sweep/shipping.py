"""Runs that come home: a run folder on a Ray node mirrored to the driver as a stream of small file
operations (put, append, rename, delete), applied to a staging copy and moved into the registry whole."""

from __future__ import annotations

import hashlib
import os
import secrets
import shutil
from pathlib import Path

from dct.core.errors import DctError
from dct.record.replay_buffer import BUFFER_FILE
from dct.registry import is_plain_name

CHUNK_BYTES = 4 << 20  # one operation carries at most this much of a file (bounded queue items)
SMALL_BYTES = 1 << 20  # files this small travel whole in one `put` (the driver replaces them atomically)
# A stopped training's replay buffer (hundreds of MB) never travels: a ship-mode cell does not write one
# (its node's copy of the run is temporary), and a resume of a shipped run starts with an empty buffer.
NOT_SHIPPED = frozenset({BUFFER_FILE})


class ShipError(DctError):
    """A shipped run folder does not fit the copy it is applied to."""


def _rel_parts(rel: str) -> list[str]:
    parts = rel.split("/")
    if not parts or not all(is_plain_name(p) for p in parts):
        raise ShipError(f"refusing a shipped path outside its run folder: {rel!r}")
    return parts


class FolderSync:
    """The sender's side: what changed in a folder since the last call, as operations. Small files
    (run.json, replaced whole, often under a reused inode number) are compared by content and sent
    whole. Logs only grow, so a large file that grew from exactly what was sent ships its new bytes,
    and a renamed one (log.mcap.partial -> log.mcap) ships as a rename; other changes ship whole."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.sent: dict[str, _Sent] = {}

    def prime(self) -> None:
        """Count the folder's present contents as already sent (the receiver holds the same copy)."""
        self.sent = {}
        for rel, st in self._scan().items():
            small = st.st_size <= SMALL_BYTES
            digest = _digest((self.folder / rel).read_bytes()) if small else None
            self.sent[rel] = _Sent.of(self.folder / rel, st, st.st_size, digest)

    def _scan(self) -> dict[str, os.stat_result]:
        out = {}
        if self.folder.is_dir():
            for p in sorted(self.folder.rglob("*")):
                if p.is_file() and not p.is_symlink() and not p.name.startswith(".") and p.name not in NOT_SHIPPED:
                    out[p.relative_to(self.folder).as_posix()] = p.stat()
        return out

    def changes(self) -> list[tuple]:
        now = self._scan()
        ops: list[tuple] = []
        for rel in [r for r in self.sent if r not in now]:
            gone = self.sent.pop(rel)
            moved_to = next((r for r, st in now.items() if r not in self.sent and gone.grown_into(self.folder / r, st)),
                            None)  # fmt: skip
            if moved_to is not None:
                ops.append(("rename", rel, moved_to))
                self.sent[moved_to] = gone
            else:
                ops.append(("delete", rel))
        for rel, st in now.items():
            sent = self.sent.get(rel)
            if st.st_size <= SMALL_BYTES:  # small files: compared by content, sent whole
                data = (self.folder / rel).read_bytes()
                if sent is None or sent.digest != _digest(data):
                    self.sent[rel] = _Sent.of(self.folder / rel, st, len(data), _digest(data))
                    ops.append(("put", rel, data))
            elif sent is not None and sent.same(st):
                continue
            elif sent is not None and sent.grown_into(self.folder / rel, st):
                ops.extend(self._tail(rel, st, sent.size))
            else:
                ops.extend([("put", rel, b""), *self._tail(rel, st, 0)])
        return ops

    def _tail(self, rel: str, st: os.stat_result, offset: int) -> list[tuple]:
        ops = []
        with open(self.folder / rel, "rb") as fh:
            fh.seek(offset)
            while offset < st.st_size and (chunk := fh.read(min(CHUNK_BYTES, st.st_size - offset))):
                ops.append(("append", rel, offset, chunk))
                offset += len(chunk)
        self.sent[rel] = _Sent.of(self.folder / rel, st, offset)
        return ops


class _Sent:
    """What was sent of one file: its inode, size and mtime then, and its last bytes (to tell a file
    that grew from one that was replaced under a reused inode number)."""

    TAIL = 64

    def __init__(self, ino: int, size: int, mtime_ns: int, tail: bytes, digest: bytes | None):
        self.ino, self.size, self.mtime_ns, self.tail, self.digest = ino, size, mtime_ns, tail, digest

    @classmethod
    def of(cls, path: Path, st: os.stat_result, size: int, digest: bytes | None = None) -> _Sent:
        return cls(st.st_ino, size, st.st_mtime_ns, _read_at(path, max(0, size - cls.TAIL), size), digest)

    def same(self, st: os.stat_result) -> bool:
        return (st.st_ino, st.st_size, st.st_mtime_ns) == (self.ino, self.size, self.mtime_ns)

    def grown_into(self, path: Path, st: os.stat_result) -> bool:
        return (st.st_ino == self.ino and self.size > SMALL_BYTES and st.st_size >= self.size
                and _read_at(path, self.size - len(self.tail), self.size) == self.tail)  # fmt: skip


def _digest(data: bytes) -> bytes:
    return hashlib.blake2b(data, digest_size=16).digest()


def _read_at(path: Path, start: int, end: int) -> bytes:
    try:
        with open(path, "rb") as fh:
            fh.seek(start)
            return fh.read(end - start)
    except OSError:
        return b""


def folder_ops(folder: Path) -> list[tuple]:
    """A whole folder as operations (how inputs such as a parent training run travel)."""
    return FolderSync(folder).changes()


def apply_ops(dest: Path, ops: list[tuple]) -> None:
    """Apply a sender's operations to the copy in `dest` (created when missing)."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for op in ops:
        kind, rel = op[0], op[1]
        target = dest.joinpath(*_rel_parts(rel))
        target.parent.mkdir(parents=True, exist_ok=True)
        if kind == "put":
            tmp = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")
            tmp.write_bytes(op[2])
            os.replace(tmp, target)
        elif kind == "append":
            size = target.stat().st_size if target.exists() else 0
            if size != op[2]:
                raise ShipError(f"{rel}: shipped bytes start at {op[2]} but the copy holds {size}")
            with open(target, "ab") as fh:
                fh.write(op[3])
        elif kind == "rename":
            os.replace(target, dest.joinpath(*_rel_parts(op[2])))
        elif kind == "delete":
            target.unlink(missing_ok=True)
        else:
            raise ShipError(f"unknown shipping operation {kind!r}")


def promote(staging: Path, runs_dir: Path, run_id: str) -> Path:
    """Move a complete staged run folder into the registry as runs/<run_id>: one rename (the folder
    appears whole); the staging folder is used up. An older copy of the same run (an interrupted training now resumed) is moved aside
    first and removed after."""
    if not is_plain_name(run_id):
        raise ShipError(f"not a run id: {run_id!r}")
    final = Path(runs_dir) / run_id
    ready = Path(runs_dir) / f".tmp-home-{secrets.token_hex(6)}"
    try:
        os.rename(staging, ready)  # same filesystem: runs/sweeps/<id>/incoming sits inside runs/
    except OSError:
        shutil.copytree(staging, ready)
        shutil.rmtree(staging, ignore_errors=True)
    old = None
    if final.exists():
        old = Path(runs_dir) / f".tmp-old-{secrets.token_hex(6)}"
        os.rename(final, old)
    try:
        os.rename(ready, final)
    except OSError:
        if old is not None:
            os.rename(old, final)
        shutil.rmtree(ready, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return final
