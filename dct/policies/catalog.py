"""The policies shipped inside the package (dct/data/policies/<name>/) and finding one by name or folder."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from dct.errors import PolicyError
from dct.policies.bundle import META_FILE, ShippedPolicy, read_policy


def shipped_root() -> Path:
    """Where the package keeps its policies (and where `dct policies export` writes by default)."""
    return Path(str(resources.files("dct.data"))) / "policies"


def shipped_policies(root: Path | None = None) -> list[ShippedPolicy]:
    """Every policy folder under `root` (default: the package's), by name."""
    root = shipped_root() if root is None else Path(root)
    if not root.is_dir():
        return []
    return [read_policy(d) for d in sorted(root.iterdir()) if (d / META_FILE).is_file() and not d.name.startswith(".")]


def find_policy(name_or_folder: str, root: Path | None = None) -> ShippedPolicy:
    """A shipped policy by name, or a policy folder by path (e.g. one `dct policies export --to` wrote)."""
    known = shipped_policies(root)
    for policy in known:
        if policy.name == name_or_folder:
            return policy
    folder = Path(name_or_folder)
    if (folder / META_FILE).is_file():
        return read_policy(folder)
    names = ", ".join(p.name for p in known) or "none shipped"
    raise PolicyError(f"no policy named {name_or_folder!r} (known: {names}; or give a policy folder)")


def locate_policy(name: str, folder: str | Path | None = None) -> ShippedPolicy:
    """A policy recorded by name and folder (a sweep group, a run's `started_from`): its folder where
    this machine has it, else by name in this machine's package (a Ray node's own install)."""
    if folder and Path(folder).is_dir():
        return read_policy(Path(folder))
    return find_policy(name)
