"""What a run records about the code that made it: the git commit and the package versions."""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata as importlib_metadata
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
    versions: dict[str, str | None] = {"python": sys.version.split()[0]}
    for name in _PACKAGES:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def code_provenance(cls: type, distribution: Any = None) -> dict[str, Any]:
    """Where a class's code comes from: its import path (module:qualname), the distribution that holds its
    module with that distribution's version (None: not part of an installed distribution, e.g. a folder on
    sys.path), whether that distribution is installed editable (direct_url.json's dir_info.editable: the
    code may differ from any release), and the sha256 of its source file (None: no file, e.g. a builtin).
    `distribution`: the importlib.metadata Distribution known to hold it (an entry point's), else looked up."""
    import hashlib
    import json

    module = sys.modules.get(cls.__module__)
    path = getattr(module, "__file__", None)
    source_sha256 = None
    if path:
        try:
            source_sha256 = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        except OSError:
            source_sha256 = None
    top = cls.__module__.split(".")[0]
    dist_name = version = editable = None
    candidates = [distribution] if distribution is not None else []
    for name in importlib_metadata.packages_distributions().get(top, []):
        try:
            candidates.append(importlib_metadata.distribution(name))
        except importlib_metadata.PackageNotFoundError:
            continue
    for dist in candidates:
        name = dist.metadata["Name"]
        dist_name, version = name, dist.version
        direct_url = dist.read_text("direct_url.json")
        try:
            editable = bool(json.loads(direct_url).get("dir_info", {}).get("editable", False)) if direct_url else False
        except (ValueError, AttributeError):
            editable = None
        break
    return {
        "import_path": f"{cls.__module__}:{cls.__qualname__}",
        "distribution": dist_name,
        "version": version,
        "editable": editable,
        "source_sha256": source_sha256,
    }
