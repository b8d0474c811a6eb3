"""Ids of registry entries (runs, sweeps) and their allocation: a folder appears whole, under an id no
other entry holds, or not at all."""

from __future__ import annotations

import datetime as dt
import os
import re
import secrets
import shutil
from collections.abc import Callable
from pathlib import Path

from dct.core.errors import DctError, InputError

ID_CHARS = re.compile(r"^[A-Za-z0-9._-]+$")
_ATTEMPTS = 100


def is_plain_name(text: str) -> bool:
    """Letters, digits, `.`, `_`, `-`, not starting with a dot: safe as one path component."""
    return bool(ID_CHARS.match(text)) and not text.startswith(".")


def new_id(created: dt.datetime, *parts: object) -> str:
    """`<yyyymmdd-hhmmss>-<parts joined by ->-<6 hex>`."""
    return "-".join([f"{created:%Y%m%d-%H%M%S}", *(str(p) for p in parts), secrets.token_hex(3)])


def not_a_folder(root: Path) -> None:
    """InputError when `root` exists but is not a folder (a file, a dangling link): a registry there is
    a mistake in --runs-dir or DCT_RUNS_DIR, never an empty registry. Existence is asked first: a
    concurrent process may create the folder between the two questions, and a folder never turns back
    into a file, so this order cannot refuse a registry that another evaluation has just made."""
    root = Path(root)
    if (root.exists() or root.is_symlink()) and not root.is_dir():
        raise InputError(f"the registry {root} cannot hold runs: it is not a folder (check --runs-dir / DCT_RUNS_DIR)")


def ensure_root(root: Path) -> Path:
    """The registry folder, created if missing; InputError when it cannot hold entries (a file, a path
    under a file, /proc, not writable)."""
    root = Path(root)
    not_a_folder(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
        if not os.access(root, os.W_OK | os.X_OK):
            raise PermissionError(13, "not writable")
    except OSError as exc:
        raise InputError(f"the registry {root} cannot hold runs: {exc.strerror or exc}") from None
    return root


def create_entry_dir(root: Path, make_id: Callable[[], str], fill: Callable[[Path, str], None], what: str) -> Path:
    """Build the entry in root/.tmp-<hex> (`fill(tmp, id)` writes its files; it is called again with a
    new id after a collision) and rename it to root/<id>. Renaming onto an existing, non-empty folder
    fails, so an id is never shared; the folder either holds everything `fill` wrote or does not exist.
    Returns the entry's folder."""
    root = ensure_root(root)
    tmp = root / f".tmp-{secrets.token_hex(8)}"
    tmp.mkdir()
    try:
        for _ in range(_ATTEMPTS):
            entry_id = make_id()
            fill(tmp, entry_id)
            try:
                os.rename(tmp, root / entry_id)
            except OSError:
                if (root / entry_id).exists():
                    continue
                raise
            return root / entry_id
        raise DctError(f"could not find a free {what} id in {root}")
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
