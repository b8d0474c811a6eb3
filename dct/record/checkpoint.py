"""Learner checkpoints: torch state dicts saved as MCAP attachments `checkpoint-<env_steps>.pt` of a run's log."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Protocol

import torch

from dct.errors import CheckpointError
from dct.record.reader import read_run_logs

PREFIX, SUFFIX = "checkpoint-", ".pt"


class _RunLike(Protocol):
    id: str
    dir: Path


def checkpoint_name(env_steps: int) -> str:
    return f"{PREFIX}{env_steps}{SUFFIX}"


def checkpoint_bytes(learner, meta: dict) -> bytes:
    """The attachment body: {"learner": learner.state_dict(), "meta": meta}."""
    buf = io.BytesIO()
    torch.save({"learner": learner.state_dict(), "meta": meta}, buf)
    return buf.getvalue()


def checkpoint_steps(run: _RunLike) -> list[int]:
    """Env steps of every checkpoint in the run's log, ascending."""
    return sorted(_attachments(run))


def load_checkpoint(run: _RunLike, step: int | None = None) -> tuple[int, dict]:
    """(env_steps, checkpoint dict) of the given step, or the latest, from the run's MCAP attachments."""
    found = _attachments(run)
    if not found:
        raise CheckpointError(f"run {run.id} has no checkpoint in its log")
    if step is None:
        step = max(found)
    elif step not in found:
        raise CheckpointError(f"run {run.id} has no checkpoint at step {step}; it has {sorted(found)}")
    try:
        ckpt = torch.load(io.BytesIO(found[step]), weights_only=True)
    except Exception as exc:  # a damaged attachment
        raise CheckpointError(f"run {run.id}: {checkpoint_name(step)} cannot be loaded: {exc}") from None
    return step, ckpt


def _attachments(run: _RunLike) -> dict[int, bytes]:
    log = read_run_logs(run.dir, topics=())
    return {
        int(name[len(PREFIX) : -len(SUFFIX)]): data
        for name, data in log.attachments.items()
        if name.startswith(PREFIX) and name.endswith(SUFFIX)
    }
