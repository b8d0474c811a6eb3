"""The shipped-policy folder: policy.pt (acting nets' state dicts), resolved.yaml (its recipe), meta.json,
curve.json (its training's episode returns) when the source run logged any, and state.pt (the whole
training state at that checkpoint: a point a new machine's training resumes from) when exported with it.

policy.pt holds {"format", "algo", "nets": {name: state_dict}} and nothing else: it loads with
`torch.load(..., weights_only=True)`; meta.json carries its sha256, so a damaged or swapped file is
refused before it is unpickled.
"""

from __future__ import annotations

import hashlib
import io
import os
import pickle
import re
import secrets
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path

import orjson

from dct.core.errors import PolicyError
from dct.core.recipe import STORED_RECIPE
from dct.core.safeload import load_json
from dct.registry import is_plain_name

FORMAT = 1
WEIGHTS_FILE, META_FILE, RECIPE_FILE, CURVE_FILE = "policy.pt", "meta.json", STORED_RECIPE, "curve.json"
STATE_FILE = "state.pt"
META_KEYS = ("name", "format", "method", "seed", "env_steps", "sha256")


@dataclass(frozen=True)
class ShippedPolicy:
    """One policy folder: its name (the folder's), meta.json and where its files are."""

    name: str
    folder: Path
    meta: dict

    @property
    def recipe_path(self) -> Path:
        return self.folder / RECIPE_FILE

    @property
    def weights_path(self) -> Path:
        return self.folder / WEIGHTS_FILE

    @property
    def has_state(self) -> bool:
        return "state_sha256" in self.meta and (self.folder / STATE_FILE).is_file()

    def curve(self) -> tuple[list[float], list[float | None]] | None:
        """(training env steps, mean episode return over agents) of the source run, or None when the
        policy ships no curve (exported before curves were, or from a run that logged no episode)."""
        path = self.folder / CURVE_FILE
        if not path.is_file():
            return None
        try:
            data = orjson.loads(path.read_bytes())
            steps, returns = list(data["env_steps"]), list(data["mean_return"])
        except (orjson.JSONDecodeError, KeyError, TypeError) as exc:
            raise PolicyError(f"policy {self.name}: {CURVE_FILE} is not a curve ({exc})") from None
        numbers = all(isinstance(s, int) for s in steps) and all(r is None or isinstance(r, int | float) for r in returns)
        if len(steps) != len(returns) or not numbers:
            raise PolicyError(f"policy {self.name}: {CURVE_FILE} is not a curve (lists of unequal length or not numbers)")
        return steps, returns


def check_name(name: str) -> str:
    if not is_plain_name(name):
        raise PolicyError(f"policy name {name!r}: use letters, digits, . _ - (it names a folder)")
    return name


def weights_bytes(algo: str, nets: dict[str, dict]) -> bytes:
    import torch

    buf = io.BytesIO()
    torch.save({"format": FORMAT, "algo": algo, "nets": nets}, buf)
    return buf.getvalue()


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def write_policy(folder: Path, weights: bytes, recipe_text: str, meta: dict, *, force: bool = False,
                 curve: dict | None = None, state: bytes | None = None) -> ShippedPolicy:
    """Write the files into `folder` all at once: built beside it, then renamed into place (an existing
    folder is replaced only with `force`). curve: {"env_steps": [...], "mean_return": [...]} or None;
    state: a checkpoint body (meta.json must carry its state_sha256) or None."""
    folder = Path(folder)
    if folder.exists() and not force:
        raise PolicyError(f"{folder} exists; --force replaces it")
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.with_name(f".{folder.name}.{secrets.token_hex(4)}.tmp")
    old = folder.with_name(f".{folder.name}.{secrets.token_hex(4)}.old")
    try:
        tmp.mkdir()
        (tmp / WEIGHTS_FILE).write_bytes(weights)
        (tmp / RECIPE_FILE).write_text(recipe_text, encoding="utf-8")
        (tmp / META_FILE).write_bytes(orjson.dumps(meta, option=orjson.OPT_INDENT_2) + b"\n")
        if curve is not None:
            (tmp / CURVE_FILE).write_bytes(orjson.dumps(curve) + b"\n")
        if state is not None:
            (tmp / STATE_FILE).write_bytes(state)
        if folder.exists():
            os.replace(folder, old)
        os.replace(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
    return read_policy(folder)


_INT, _NUM, _STR, _DICT, _NONE = (int,), (int, float), (str,), (dict,), (type(None),)
# the type of every meta.json field dct reads (a bool is never an int here); fields beyond are kept as they are
META_TYPES: dict[str, tuple[type, ...]] = {
    "name": _STR, "format": _INT, "method": _STR, "seed": _INT, "env_steps": _INT, "sha256": _STR,
    "label": _STR, "recipe": _STR, "channel": _STR, "nets": (list,), "bytes": _INT, "state_sha256": _STR,
    "source_run": _STR + _NONE, "source_git": _DICT + _NONE, "exported": _STR, "training": _DICT + _NONE,
    "eval": _DICT + _NONE,
}  # fmt: skip
SUB_TYPES: dict[str, dict[str, tuple[type, ...]]] = {
    "training": {"env_steps": _INT + _NONE, "updates": _INT + _NONE, "wall_s": _NUM + _NONE, "resumes": (list,),
                 "run_status": _STR + _NONE},
    "eval": {"eval_run": _STR, "episodes": _INT, "collided_episodes": _INT, "string_stability": (list,),
             "mean_string_stability": _NUM + _NONE, "test": _DICT + _NONE},
}  # fmt: skip
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


def _type_name(types: tuple[type, ...]) -> str:
    names = {int: "an integer", float: "a number", str: "a string", dict: "a mapping", list: "a list",
             type(None): "null"}  # fmt: skip
    return " or ".join(dict.fromkeys(names[t] for t in types if not (t is int and float in types)))


def _meta_problem(meta: dict) -> str | None:
    """The first field of meta.json that has the wrong type or value, as `field: what it should be`."""
    def wrong(prefix: str, data: dict, types: dict[str, tuple[type, ...]]) -> str | None:
        for key, want in types.items():
            if key in data and (isinstance(data[key], bool) or not isinstance(data[key], want)):
                return f"{prefix}{key} is {type(data[key]).__name__}, expected {_type_name(want)}"
        return None

    problem = wrong("", meta, META_TYPES)  # the sections' own types first: the fields below read into them
    for sub, fields in SUB_TYPES.items():
        problem = problem or (wrong(f"{sub}.", meta[sub], fields) if isinstance(meta.get(sub), dict) else None)
    if problem:
        return problem
    test = (meta.get("eval") or {}).get("test")
    problem = wrong("eval.test.", test, {"mean_string_stability": _NUM + _NONE}) if isinstance(test, dict) else None
    if problem:
        return problem
    for key in ("seed", "env_steps", "bytes"):
        if key in meta and not 0 <= meta[key] < 2**63:
            return f"{key} is {meta[key]}, expected 0 to 2**63"
    for key in ("sha256", "state_sha256"):
        if key in meta and not _HEX64.match(meta[key]):
            return f"{key} is not 64 hex digits"
    return None


def read_policy(folder: Path) -> ShippedPolicy:
    """The policy in `folder`: its meta.json, every field dct reads checked for its type."""
    folder = Path(folder)
    path = folder / META_FILE
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise PolicyError(f"{folder} is not a policy folder (no {META_FILE})") from None
    except OSError as exc:
        raise PolicyError(f"cannot read {path}: {exc.strerror or exc.__class__.__name__}") from None
    meta = load_json(raw, str(path), PolicyError)
    if not isinstance(meta, dict):
        raise PolicyError(f"{path} is not a JSON object")
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise PolicyError(f"{path} lacks {', '.join(missing)}")
    problem = _meta_problem(meta)
    if problem:
        raise PolicyError(f"{path}: {problem}")
    if meta["format"] != FORMAT:
        raise PolicyError(f"policy {folder.name}: format {meta['format']!r}, this dct reads format {FORMAT}")
    return ShippedPolicy(folder.name, folder, meta)


def load_nets(policy: ShippedPolicy) -> dict[str, dict]:
    """The acting nets' state dicts, after the file's sha256 matched meta.json; tensors and plain data only."""
    import torch

    try:
        data = policy.weights_path.read_bytes()
    except FileNotFoundError:
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} is missing") from None
    digest = sha256(data)
    if digest != policy.meta["sha256"]:
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} does not match the sha256 in {META_FILE} (damaged?)")
    listed = listed_sha256(policy)
    if listed is not None and digest != listed:
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} is not the one the package lists in {SUMS_FILE} "
                          "(altered, with its meta.json sha256 recomputed)")
    archive_problem = zip_problem(data)
    if archive_problem:
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} is damaged ({archive_problem}); refused")
    try:
        payload = torch.load(io.BytesIO(data), weights_only=True)
    except pickle.UnpicklingError:
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} holds objects other than tensors; refused") from None
    except (RuntimeError, ValueError, EOFError, OSError) as exc:  # what torch says of a malformed archive
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} does not load ({str(exc).splitlines()[0][:200]})") from None
    nets = payload.get("nets") if isinstance(payload, dict) else None
    if not isinstance(nets, dict) or payload.get("algo") != policy.meta["method"]:
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} is not a {policy.meta['method']} policy")
    return nets


SUMS_FILE = "SHA256SUMS"  # in the package's policies folder: `<sha256>  <name>/policy.pt` per shipped policy


def zip_problem(data: bytes) -> str | None:
    """What is wrong with a torch archive (a zip): not a zip, or a member whose bytes fail its CRC-32.
    torch.load reads members without checking their CRCs, so altered weights would load."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            bad = archive.testzip()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, ValueError, NotImplementedError) as exc:
        return f"not a readable zip archive: {exc}"
    return f"member {bad} fails its CRC-32" if bad else None


def shipped_sums(root: Path) -> dict[str, str]:
    """{"<name>/policy.pt": sha256} of the hash list in `root` (empty when it has none)."""
    try:
        text = (Path(root) / SUMS_FILE).read_text(encoding="utf-8")
    except FileNotFoundError:
        return {}
    sums = {}
    for line in text.splitlines():
        digest, _, path = line.strip().partition("  ")
        if digest and path:
            sums[path] = digest
    return sums


def listed_sha256(policy: ShippedPolicy) -> str | None:
    """The sha256 the hash list of the policy's parent folder records for its weights, or None when the
    folder has no list or the list does not name it (a user's own export)."""
    return shipped_sums(policy.folder.parent).get(f"{policy.name}/{WEIGHTS_FILE}")


def record_sum(root: Path, name: str, digest: str) -> None:
    """Add or replace a policy's line in `root`'s hash list (export into a folder that keeps one)."""
    from dct.registry import write_text_atomic

    sums = shipped_sums(root)
    sums[f"{name}/{WEIGHTS_FILE}"] = digest
    write_text_atomic(Path(root) / SUMS_FILE, "".join(f"{d}  {p}\n" for p, d in sorted(sums.items())))


def load_state(policy: ShippedPolicy) -> tuple[int, dict]:
    """(env steps, checkpoint dict) of the training state the policy ships, after its sha256 matched."""
    from dct.record.checkpoint import decode_checkpoint

    if not policy.has_state:
        raise PolicyError(f"policy {policy.name} ships no training state (export it with --with-state)")
    try:
        data = (policy.folder / STATE_FILE).read_bytes()
    except FileNotFoundError:
        raise PolicyError(f"policy {policy.name}: {STATE_FILE} is missing") from None
    if sha256(data) != policy.meta["state_sha256"]:
        raise PolicyError(f"policy {policy.name}: {STATE_FILE} does not match the state_sha256 in {META_FILE} (damaged?)")
    step = int(policy.meta["env_steps"])
    return step, decode_checkpoint(f"policy {policy.name}", step, data)
