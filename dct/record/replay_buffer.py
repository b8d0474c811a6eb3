"""A stopped training's replay buffer, kept beside its run as buffer.npz so that a resume continues with it."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from dct.core.errors import DctError
from dct.record.checkpoint import error_line

BUFFER_FILE = "buffer.npz"
_STEP_KEY = "env_steps"  # the checkpoint the transitions belong with


def save_buffer(run_dir: str | Path, buffer, env_steps: int) -> Path:
    """Write the buffer's transitions for the checkpoint at `env_steps` (uncompressed: 364 MB for a full
    200k-row paper buffer, ~1.3 s here); written aside and renamed, so a kill leaves the old file or
    the new one, never half of one (a killed write's leftover is removed by the next save or drop)."""
    path = Path(run_dir) / BUFFER_FILE
    _drop_leftovers(Path(run_dir))
    tmp = path.with_name(f".{BUFFER_FILE}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **buffer.snapshot(), **{_STEP_KEY: np.asarray(env_steps)})
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_buffer(run_dir: str | Path, buffer, env_steps: int) -> tuple[int, str | None]:
    """(rows restored, why none were): the run's buffer.npz into `buffer` if it was saved with the
    checkpoint at `env_steps`; a missing, stale (another checkpoint's), unreadable or foreign file
    restores nothing and leaves the buffer empty, as a resume always was before."""
    path = Path(run_dir) / BUFFER_FILE
    if not path.is_file():
        return 0, "no buffer.npz (the run was not stopped by dct, or finished)"
    try:
        with np.load(path, allow_pickle=False) as saved:
            if _STEP_KEY not in saved.files or saved[_STEP_KEY].shape != ():
                return 0, "buffer.npz unreadable: no checkpoint step in it"
            saved_at = int(saved[_STEP_KEY])
            if saved_at != env_steps:
                return 0, f"buffer.npz belongs with step {saved_at:,}, the resume starts from {env_steps:,}"
            snapshot = {k: saved[k] for k in saved.files if k != _STEP_KEY}
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
        return 0, f"buffer.npz unreadable: {error_line(exc)}"
    try:
        buffer.restore(snapshot)
    except DctError as exc:
        return 0, f"buffer.npz does not fit this learner: {error_line(exc)}"
    return len(buffer), None


def _drop_leftovers(run_dir: Path) -> None:
    for tmp in run_dir.glob(f".{BUFFER_FILE}.*.tmp"):
        tmp.unlink(missing_ok=True)


def drop_buffer(run_dir: str | Path) -> None:
    """A finished training needs no buffer to resume with: free its disk."""
    (Path(run_dir) / BUFFER_FILE).unlink(missing_ok=True)
    _drop_leftovers(Path(run_dir))
