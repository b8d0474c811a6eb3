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
import secrets
import shutil
from dataclasses import dataclass
from pathlib import Path

import orjson

from dct.errors import PolicyError
from dct.recipe import STORED_RECIPE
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


def read_policy(folder: Path) -> ShippedPolicy:
    """The policy in `folder` (its meta.json checked for the fields every policy has)."""
    folder = Path(folder)
    try:
        meta = orjson.loads((folder / META_FILE).read_bytes())
    except FileNotFoundError:
        raise PolicyError(f"{folder} is not a policy folder (no {META_FILE})") from None
    except orjson.JSONDecodeError as exc:
        raise PolicyError(f"{folder / META_FILE} is not JSON ({exc})") from None
    missing = [k for k in META_KEYS if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise PolicyError(f"{folder / META_FILE} lacks {', '.join(missing)}")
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
    if sha256(data) != policy.meta["sha256"]:
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} does not match the sha256 in {META_FILE} (damaged?)")
    try:
        payload = torch.load(io.BytesIO(data), weights_only=True)
    except pickle.UnpicklingError:
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} holds objects other than tensors; refused") from None
    nets = payload.get("nets") if isinstance(payload, dict) else None
    if not isinstance(nets, dict) or payload.get("algo") != policy.meta["method"]:
        raise PolicyError(f"policy {policy.name}: {WEIGHTS_FILE} is not a {policy.meta['method']} policy")
    return nets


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
