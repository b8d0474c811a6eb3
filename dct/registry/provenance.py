"""What a run records about the code that made it: the git commit and the package versions."""

from __future__ import annotations

import hashlib
import json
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


def _distribution_of(module_name: str) -> Any:
    """The installed distribution that holds the module's top-level package, or None. The distribution of
    the same name first (dct, most plugins: one lookup); else those whose metadata sits in the folder the
    package was imported from (an installed package's metadata lies beside it: a folder that merely is on
    sys.path has none, and costs nothing)."""
    from importlib import metadata as importlib_metadata  # slow to import; only a new run needs it

    top = module_name.split(".")[0]
    if top == "__main__":
        return None
    try:
        dist = importlib_metadata.distribution(top)
        listed = dist.read_text("top_level.txt")
        if listed is None or top in listed.split():
            return dist
    except importlib_metadata.PackageNotFoundError:
        pass
    root = _import_root(top)
    if root is None:
        return None
    dists = list(importlib_metadata.distributions(path=[str(root)]))
    for dist in dists:  # top_level.txt first: one small file, where RECORD is a long one
        if top in (dist.read_text("top_level.txt") or "").split():
            return dist
    for dist in dists:
        files = {Path(str(f)).parts[0] for f in (dist.files or [])}
        if top in files or f"{top}.py" in files:
            return dist
    return None


def _import_root(top: str) -> Path | None:
    """The sys.path folder a top-level package or module was imported from."""
    module = sys.modules.get(top)
    file = getattr(module, "__file__", None)
    if not file:
        return None
    path = Path(file).resolve()
    return path.parent.parent if path.name == "__init__.py" else path.parent


def code_provenance(cls: type, distribution: Any = None) -> dict[str, Any]:
    """Where a class's code comes from: its import path (module:qualname), the distribution that holds its
    module with that distribution's version (None: not part of an installed distribution, e.g. a folder on
    sys.path), whether that distribution is installed editable (direct_url.json's dir_info.editable: the
    code may differ from any release), and the sha256 of its source file (None: no file, e.g. a builtin).
    `distribution`: the importlib.metadata Distribution known to hold it (an entry point's), else looked up."""
    module = sys.modules.get(cls.__module__)
    path = getattr(module, "__file__", None)
    source_sha256 = None
    if path:
        try:
            source_sha256 = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        except OSError:
            source_sha256 = None
    dist_name = version = editable = None
    dist = distribution if distribution is not None else _distribution_of(cls.__module__)
    if dist is not None:
        dist_name, version = dist.metadata["Name"], dist.version
        direct_url = dist.read_text("direct_url.json")
        try:
            editable = bool(json.loads(direct_url).get("dir_info", {}).get("editable", False)) if direct_url else False
        except (ValueError, AttributeError):
            editable = None
    return {
        "import_path": f"{cls.__module__}:{cls.__qualname__}",
        "distribution": dist_name,
        "version": version,
        "editable": editable,
        "source_sha256": source_sha256,
    }
