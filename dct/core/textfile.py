"""Reading a user's text file (recipe, resolved.yaml, leader CSV) with one clear error for every way it
can fail: missing, a folder, unreadable, too large, not UTF-8."""

from __future__ import annotations

from pathlib import Path

from dct.core.errors import InputError

MAX_TEXT_BYTES = 64 * 1024 * 1024  # no recipe or leader profile comes near; a bigger file is a mistake


def read_text(path: str | Path, what: str = "file", max_bytes: int = MAX_TEXT_BYTES,
              error: type[Exception] = InputError) -> str:
    """The UTF-8 text of `path`, or `error` naming the file and the reason."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise error(f"{what} {p} is {size:,} bytes; the limit is {max_bytes:,}")
        data = p.read_bytes()
    except OSError as exc:
        raise error(f"cannot read {what} {p}: {exc.strerror or exc.__class__.__name__}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {p} is not UTF-8 text (byte {exc.start}: {exc.reason})") from None
