"""The policies shipped inside the package (dct/data/policies/<name>/), finding one by name or folder, and
each learning method's recommended policy family (dct/data/policies/recommended.yaml)."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

from dct.core.errors import PolicyError
from dct.core.recipe import PlatoonConfig
from dct.core.safeload import load_yaml
from dct.methods import METHODS, senses
from dct.policies.bundle import META_FILE, ShippedPolicy, read_policy

RECOMMENDED_FILE = "recommended.yaml"  # in a policies folder: method name -> its recommended policy family
_SEED = re.compile(r"-s(\d+)$")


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


def family_name(name: str) -> str:
    """The family of a policy name: the name less its seed suffix (-s0, -s1, ...)."""
    return _SEED.sub("", name)


def recommended(root: Path | None = None) -> dict[str, str]:
    """Method name -> its recommended policy family, as the folder's recommended.yaml records it ({} when
    the folder has none); a file that names no learning method, or no family, is a PolicyError."""
    path = (shipped_root() if root is None else Path(root)) / RECOMMENDED_FILE
    if not path.is_file():
        return {}
    data = load_yaml(path.read_text(encoding="utf-8"), str(path), PolicyError) or {}
    if not isinstance(data, dict):
        raise PolicyError(f"{path}: not a mapping of method name to policy family")
    for name, family in data.items():
        if name not in METHODS or not METHODS[name].learns:
            raise PolicyError(f"{path}: {name!r} is not a learning method ({', '.join(m for m in METHODS if METHODS[m].learns)})")
        if not isinstance(family, str) or not family:
            raise PolicyError(f"{path}: {name}: the recommended family is a policy name, not {family!r}")
    return dict(data)


def family_members(family: str, policies: list[ShippedPolicy]) -> list[ShippedPolicy]:
    """The policies of a family: the one policy of that exact name, else every NAME-sN, by seed."""
    exact = [p for p in policies if p.name == family]
    if exact:
        return exact
    seeded = [p for p in policies if _SEED.search(p.name) and family_name(p.name) == family]
    return sorted(seeded, key=lambda p: int(_SEED.search(p.name).group(1)))


def recommended_policies(root: Path | None = None) -> dict[str, list[ShippedPolicy]]:
    """Method name -> the shipped policies of its recommended family (every seed); a recommendation whose
    family is not shipped, or whose policies are another method's, is a PolicyError."""
    policies = shipped_policies(root)
    out = {}
    for name, family in recommended(root).items():
        members = family_members(family, policies)
        if not members:
            raise PolicyError(f"{RECOMMENDED_FILE}: {name}: no shipped policy {family} or {family}-sN")
        wrong = [p.name for p in members if p.meta["method"] != name]
        if wrong:
            raise PolicyError(f"{RECOMMENDED_FILE}: {name}: {', '.join(wrong)} is another method's policy")
        out[name] = members
    return out


def resolve_policies(name_or_method: str, root: Path | None = None) -> list[ShippedPolicy]:
    """What `--policy X` runs: the policy named X; for a learning method's name, its recommended family
    (every seed: seed-level intervals need them all); else a policy folder at path X."""
    known = shipped_policies(root)
    if any(p.name == name_or_method for p in known):
        return [find_policy(name_or_method, root)]
    if name_or_method in METHODS:
        families = recommended_policies(root)
        if name_or_method not in families:
            with_one = ", ".join(families) or "none"
            raise PolicyError(f"{name_or_method} has no recommended shipped policy (methods with one: {with_one}; "
                              "`dct policies` lists them)")
        return families[name_or_method]
    return [find_policy(name_or_method, root)]


def policy_senses(policy: ShippedPolicy) -> str:
    """What the policy drives on (methods.senses of its recipe): its radar setting and residual base."""
    data = load_yaml(policy.recipe_path.read_text(encoding="utf-8"), str(policy.recipe_path), PolicyError) or {}
    platoon, algo = data.get("platoon") or {}, data.get("algo") or {}
    return senses(policy.meta["method"], bool(platoon.get("radar", PlatoonConfig.model_fields["radar"].default)), bool(algo.get("residual")))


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
