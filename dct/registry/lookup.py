"""Finding a registry entry by its id or a unique prefix of it, never outside its folder."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from dct.core.errors import AmbiguousRunId, RunNotFound
from dct.registry.ids import is_plain_name, not_a_folder

MAX_CANDIDATES = 10  # an ambiguous prefix lists at most this many matches
MAX_ID_CHARS = 255  # one path component on every file system dct runs on


def find_entry(
    root: Path, id_or_prefix: str | None, is_entry: Callable[[Path], bool], noun: str,
    not_found: type[RunNotFound] = RunNotFound, ambiguous: type[RunNotFound] = AmbiguousRunId,
) -> Path:
    """The folder root/<id> that `is_entry`, or the only such folder whose name starts with the key.
    Keys that are not plain names (a path, `..`, a dot name) are refused before touching the disk."""
    root = Path(root)
    key = (id_or_prefix or "").strip()
    if len(key) > MAX_ID_CHARS:
        raise not_found(f"not a {noun} id: {len(key)} characters, at most {MAX_ID_CHARS}")
    if not key or not is_plain_name(key):
        raise not_found(f"not a {noun} id: {id_or_prefix!r}")
    not_a_folder(root)
    exact = root / key
    if exact.is_dir() and is_entry(exact):
        return exact
    entries = root.iterdir() if root.is_dir() else []
    matches = sorted(p.name for p in entries if p.name.startswith(key) and p.is_dir() and is_entry(p))
    if not matches:
        raise not_found(f"no {noun} matches {key!r} in {root}/")
    if len(matches) > 1:
        shown = matches[:MAX_CANDIDATES]
        more = f" and {len(matches) - len(shown)} more" if len(matches) > len(shown) else ""
        raise ambiguous(f"{key!r} matches {len(matches)} {noun}s: {', '.join(shown)}{more}")
    return root / matches[0]
