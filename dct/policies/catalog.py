"""The policies shipped inside the package (dct/data/policies/<name>/) and finding one by name or folder."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from dct.core.errors import PolicyError
from dct.policies.bundle import META_FILE, ShippedPolicy, read_policy


def shipped_root() -> Path:
    """Where the package keeps its policies (and where `dct policies export` writes by default)."""
    return Path(str(resources.files("dct.data"))) / "policies"


def shipped_policies(root: Path | None = None) -> list[ShippedPolicy]:
    """Every policy folder under `root` (default: the package's), by name; one that does not read is a
    PolicyError."""
    root = shipped_root() if root is None else Path(root)
    return [read_policy(d) for d in _policy_folders(root)]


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


def locate_policy(name: str, folder: str | Path | None = None, sha256: str | None = None) -> ShippedPolicy:
    """A policy recorded by name, folder and the sha256 of its weights (a sweep group, a run's
    `started_from`): its folder where this machine has it, else by name in this machine's package; one
    whose weights are not the recorded ones is a PolicyError (re-exported, or another checkout's)."""
    policy = read_policy(Path(folder)) if folder and Path(folder).is_dir() else find_policy(name)
    if sha256 and policy.meta.get("sha256") != sha256:
        raise PolicyError(f"policy {name} at {policy.folder} is not the one recorded (its policy.pt sha256 differs)")
    return policy


def readable_policies(root: Path) -> tuple[list[ShippedPolicy], list[str]]:
    """Every policy folder under `root` that reads, and "name: why" for each one that does not."""
    good, bad = [], []
    for d in _policy_folders(Path(root)):
        try:
            good.append(read_policy(d))
        except PolicyError as exc:
            bad.append(f"{d.name}: {exc}")
    return good, bad


def _policy_folders(root: Path) -> list[Path]:
    """The folders under `root` that hold a policy (a meta.json; hidden ones are staging), by name."""
    if not root.is_dir():
        return []
    return [d for d in sorted(root.iterdir()) if (d / META_FILE).is_file() and not d.name.startswith(".")]
