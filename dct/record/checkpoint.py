"""Learner checkpoints: torch state dicts saved as MCAP attachments `checkpoint-<env_steps>.pt` of a run's log."""

from __future__ import annotations

import io
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from dct.core.errors import CheckpointError
from dct.record.reader import read_run_logs

PREFIX, SUFFIX = "checkpoint-", ".pt"
META_KEYS = ("env_steps", "log_ns")  # what a resume needs from a checkpoint's meta


class _RunLike(Protocol):
    id: str
    dir: Path


def checkpoint_name(env_steps: int) -> str:
    return f"{PREFIX}{env_steps}{SUFFIX}"


def checkpoint_bytes(learner, meta: dict) -> bytes:
    """The attachment body: {"learner": learner.state_dict(), "meta": meta}."""
    import torch  # here, not at the top: `dct runs` and `dct --help` reach this module and need no torch

    buf = io.BytesIO()
    torch.save({"learner": learner.state_dict(), "meta": meta}, buf)
    return buf.getvalue()


def checkpoint_steps(run: _RunLike) -> list[int]:
    """Env steps of every checkpoint in the run's log, ascending."""
    return sorted(_attachments(read_run_logs(run.dir, topics=())))


def load_checkpoint(run: _RunLike, step: int | None = None, damage: list[str] | None = None) -> tuple[int, dict]:
    """(env_steps, checkpoint dict) of the given step, or the latest, from the run's MCAP attachments.

    Without `step`, a run that finished cleanly (done / interrupted: its last checkpoint is at its
    env_steps) whose newest checkpoint is missing, i.e. damaged in the log, is refused rather than
    silently replaced by an older one; naming the step takes that older one on purpose. What a damaged
    log lost is appended to `damage` when given (the caller says it)."""
    log = read_run_logs(run.dir, topics=())
    if damage is not None and log.recovered:
        damage.append(f"run {run.id}: {log.recovered} ({log.bytes_unread:,} bytes unreadable)")
    found = _attachments(log)
    if not found:
        raise CheckpointError(f"run {run.id} has no readable checkpoint in its log{_damage(log)}")
    if step is None:
        step = max(found)
        info = getattr(run, "info", {}) or {}
        expected = info.get("env_steps")
        if info.get("status") in ("done", "interrupted") and isinstance(expected, int) and expected > step:
            raise CheckpointError(
                f"run {run.id}: its newest checkpoint ({checkpoint_name(expected)}) is missing or damaged"
                f"{_damage(log)}; --checkpoint STEP uses an older one: {sorted(found)}"
            )
    elif step not in found:
        raise CheckpointError(f"run {run.id} has no checkpoint at step {step}; it has {sorted(found)}")
    return step, _decode(run, step, found[step])


def _decode(run: _RunLike, step: int, data: bytes) -> dict:
    return decode_checkpoint(f"run {run.id}", step, data)


def decode_checkpoint(owner: str, step: int, data: bytes) -> dict:
    """The checkpoint dict of one attachment body (or a policy's state.pt); CheckpointError, naming
    `owner`, when it is damaged or not dct's."""
    import torch

    try:
        ckpt = torch.load(io.BytesIO(data), weights_only=True)
    except pickle.UnpicklingError:
        # torch's own message suggests weights_only=False: never pass that on for a file from a log
        raise CheckpointError(
            f"{owner}: {checkpoint_name(step)} holds objects other than tensors and plain data; "
            "dct refuses to unpickle it"
        ) from None
    except Exception as exc:  # a damaged attachment
        raise CheckpointError(f"{owner}: {checkpoint_name(step)} cannot be loaded ({type(exc).__name__})") from None
    meta = ckpt.get("meta") if isinstance(ckpt, dict) else None
    if not isinstance(ckpt.get("learner") if isinstance(ckpt, dict) else None, dict) or not isinstance(meta, dict) or \
            not all(isinstance(meta.get(k), int) for k in META_KEYS):
        raise CheckpointError(
            f"{owner}: {checkpoint_name(step)} is not a dct checkpoint (needs learner and meta {', '.join(META_KEYS)})"
        )
    return ckpt


@dataclass(frozen=True)
class CheckpointTime:
    """When a checkpoint was written: env steps and wall seconds of training, and where the time comes from."""

    env_steps: int
    wall_s: float | None
    wall_from: str  # "meta": the run's own training clock; "clock": written minus the run's start; "": unknown


def checkpoint_times(run: _RunLike) -> list[CheckpointTime]:
    """Every checkpoint of the run's log with its training wall time, ascending.

    The checkpoint's meta `wall_s` when the run recorded it (training time summed over segments); else
    the wall clock when the attachment was written minus the run's `created` (a resumed run's pauses
    between segments included)."""
    from dct.record.options import run_start_ns

    log = read_run_logs(run.dir, topics=())
    start_ns = run_start_ns(getattr(run, "info", {}) or {})
    out = []
    for step, data in sorted(_attachments(log).items()):
        try:
            recorded = _decode(run, step, data)["meta"].get("wall_s")
        except CheckpointError:
            recorded = None  # a damaged checkpoint still has the time it was written
        created_ns = log.attachment_created_ns.get(checkpoint_name(step), 0)
        if isinstance(recorded, int | float):
            out.append(CheckpointTime(step, float(recorded), "meta"))
        elif start_ns and created_ns > start_ns:
            out.append(CheckpointTime(step, (created_ns - start_ns) / 1e9, "clock"))
        else:
            out.append(CheckpointTime(step, None, ""))
    return out


def _damage(log) -> str:
    return f" ({log.recovered})" if log.recovered else ""


def _attachments(log) -> dict[int, bytes]:
    """Checkpoint attachments by env step; a name that is not checkpoint-<digits>.pt is not one."""
    out = {}
    for name, data in log.attachments.items():
        digits = name[len(PREFIX) : -len(SUFFIX)]
        if name.startswith(PREFIX) and name.endswith(SUFFIX) and digits.isascii() and digits.isdigit():
            out[int(digits)] = data
    return out


def restore_learner(learner, ckpt: dict, run: _RunLike, step: int) -> None:
    """Load a checkpoint's state into a learner; a state that does not fit its networks is CheckpointError.

    The one place torch's loading errors become the user's message (one line: torch's spans several)."""
    try:
        learner.load_state_dict(ckpt["learner"])
    except (RuntimeError, KeyError, ValueError, TypeError, IndexError) as exc:
        raise CheckpointError(
            f"run {run.id}: {checkpoint_name(step)} does not fit this recipe's networks ({error_line(exc)})"
        ) from None


def error_line(exc: Exception) -> str:
    """A load_state_dict error on one line (torch lists every mismatched tensor on its own), or its type."""
    return " ".join(str(exc).split())[:200] or type(exc).__name__
