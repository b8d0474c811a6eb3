"""What a run records about the code that made it: the git commit and the package versions."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

_PACKAGES = ("dct", "numpy", "torch", "pydantic", "mcap", "orjson", "libsumo", "eclipse-sumo", "pettingzoo")


def git_state() -> dict[str, Any]:
    """Commit and dirty flag of the checkout dct is imported from; nulls when it is not a git checkout
    (an installed wheel) or git is missing."""
    src = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=src, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        porcelain = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=src,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit or None, "dirty": bool(porcelain.strip())}


def package_versions() -> dict[str, str | None]:
    """Python and the versions of the packages a run's results depend on (None: not installed)."""
    from importlib import metadata as importlib_metadata  # slow to import; only a new run needs it

    versions: dict[str, str | None] = {"python": sys.version.split()[0]}
    for name in _PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = None
    return versions
