"""Runs that come home: a run folder on a Ray node mirrored to the driver as a stream of small file
operations (put, append, rename, delete), applied to a staging copy and moved into the registry whole."""

from __future__ import annotations

import os
import secrets
import shutil
from pathlib import Path

from dct.errors import DctError
from dct.registry import is_plain_name

CHUNK_BYTES = 4 << 20  # one operation carries at most this much of a file (bounded queue items)
SMALL_BYTES = 1 << 20  # files this small travel whole in one `put` (the driver replaces them atomically)


class ShipError(DctError):
    """A shipped run folder does not fit the copy it is applied to."""


def _rel_parts(rel: str) -> list[str]:
    parts = rel.split("/")
    if not parts or not all(is_plain_name(p) for p in parts):
        raise ShipError(f"refusing a shipped path outside its run folder: {rel!r}")
    return parts


class FolderSync:
    """The sender's side: what changed in a folder since the last call, as operations. Files only grow
    or are replaced whole (logs are appended, run.json is renamed over): a grown file with the same
    inode ships only its new bytes, a renamed one (log.mcap.partial -> log.mcap) ships a rename."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.sent: dict[str, tuple[int, int]] = {}  # rel path -> (inode, bytes sent)

    def prime(self) -> None:
        """Count the folder's present contents as already sent (the receiver holds the same copy)."""
        self.sent = {rel: (st.st_ino, st.st_size) for rel, st in self._scan().items()}

    def _scan(self) -> dict[str, os.stat_result]:
        out = {}
        if self.folder.is_dir():
            for p in sorted(self.folder.rglob("*")):
                if p.is_file() and not p.is_symlink() and not p.name.startswith("."):
                    out[p.relative_to(self.folder).as_posix()] = p.stat()
        return out

    def changes(self) -> list[tuple]:
        now = self._scan()
        ops: list[tuple] = []
        for rel in [r for r in self.sent if r not in now]:
            moved_to = next((r for r, st in now.items() if st.st_ino == self.sent[rel][0] and r not in self.sent), None)
            if moved_to is not None:
                ops.append(("rename", rel, moved_to))
                self.sent[moved_to] = self.sent.pop(rel)
            else:
                ops.append(("delete", rel))
                del self.sent[rel]
        for rel, st in now.items():
            ino, sent = self.sent.get(rel, (None, 0))
            if ino != st.st_ino or st.st_size < sent:
                ops.extend(self._whole(rel, st))
            elif st.st_size > sent:
                ops.extend(self._tail(rel, sent))
        return ops

    def _whole(self, rel: str, st: os.stat_result) -> list[tuple]:
        if st.st_size <= SMALL_BYTES:
            data = (self.folder / rel).read_bytes()
            self.sent[rel] = (st.st_ino, len(data))
            return [("put", rel, data)]
        self.sent[rel] = (st.st_ino, 0)
        return [("put", rel, b""), *self._tail(rel, 0)]

    def _tail(self, rel: str, offset: int) -> list[tuple]:
        ops = []
        with open(self.folder / rel, "rb") as fh:
            fh.seek(offset)
            while chunk := fh.read(CHUNK_BYTES):  # up to the size now; a later call ships the rest
                ops.append(("append", rel, offset, chunk))
                offset += len(chunk)
        self.sent[rel] = (self.sent[rel][0], offset)
        return ops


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
