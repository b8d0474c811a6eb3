"""`dct export --tensorboard`: a training run's scalars and its checkpoint evals' S_i as TensorBoard event files."""

from __future__ import annotations

from pathlib import Path

from dct.analysis.checkpoint_curve import curve_rows
from dct.record.tensorboard import checkpoint_eval_scalars, write_checkpoint_evals, write_tensorboard
from dct.registry import Run


def export_tensorboard(runs_dir: Path, run: Run, out_dir: Path) -> tuple[Path, int]:
    """out_dir/<run id>: the training scalars (write_tensorboard), and below them the S_i of every checkpoint
    eval the registry holds of the run (write_checkpoint_evals), the layout `dct train --tensorboard` writes
    live; returns (folder, scalars written)."""
    folder, n = write_tensorboard(run.dir, out_dir, run.id)
    return folder, n + write_checkpoint_evals(folder, checkpoint_eval_scalars(curve_rows(runs_dir, run)))
