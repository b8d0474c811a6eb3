"""`dct export`: a run's log as pandas-ready tables (parquet or csv) and/or TensorBoard scalars."""

from __future__ import annotations

import enum
from pathlib import Path

import typer

from dct.cli.common import RunsDir, console, runs_dir_default, say_damage, user_errors


class TableFormat(enum.StrEnum):
    parquet = "parquet"
    csv = "csv"


def export_command(
    run_id: str = typer.Argument(..., help="run id or unique prefix"),
    fmt: TableFormat | None = typer.Option(
        None, "--format", case_sensitive=False,
        help="table format: parquet (pyarrow, installed with dct) or csv (needs nothing extra); "
        "default parquet unless only --tensorboard is given",
    ),
    out: Path | None = typer.Option(None, "--out", help="folder for the tables (default: runs/<id>/export)"),
    tensorboard: Path | None = typer.Option(
        None, "--tensorboard", help="also write the run's training scalars as TensorBoard event files under "
        "DIR/<run id>, its checkpoint evals' S_i under DIR/<run id>/checkpoint_evals (view with: tensorboard "
        "--logdir DIR)",
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    runs_dir: RunsDir = None,
) -> None:
    """Export a run as pandas-ready tables (parquet or csv) and/or TensorBoard scalars.

    Both tables lead with run_id, method, split, env and episode. steps.<fmt> has one row per env,
    episode, step and vehicle (cav, 0 = the leader): its state, and the delay, loss and use of every
    sender's information as that vehicle received it (delay_ms_from_<s>, dropped_from_<s>,
    used_from_<s>; s = 0 is the leader). episodes.<fmt> has one row per episode and CAV with every
    metric. Read them with pandas.read_parquet or pandas.read_csv."""
    from dct.analysis.loaders import load_traces, run_method, traces_metrics
    from dct.cli.progress import step_progress
    from dct.export import export_tables, export_tensorboard
    from dct.registry import find_run

    with user_errors():
        root = runs_dir or runs_dir_default()
        run = find_run(root, run_id)
        if tensorboard is not None:
            folder, n = export_tensorboard(root, run, tensorboard)
            console.print(f"tensorboard: {n:,} scalars -> {folder} (tensorboard --logdir {tensorboard})",
                          soft_wrap=True)
        if fmt is None and tensorboard is not None:
            return
        traces, note = load_traces(run, topics=("/comm/delay", "/comm/drop", "/comm/adjacency"))
        say_damage([note])
        per_episode = traces_metrics(run, traces)["per_episode"]
        target = out or run.dir / "export"
        with step_progress("export", sum(tr.n_steps for tr in traces), quiet) as advance:
            written = export_tables(traces, per_episode, target, (fmt or TableFormat.parquet).value, advance,
                                    run_id=run.id, method=run_method(run))
    for name, (path, rows) in written.items():
        console.print(f"{name}: {rows:,} rows -> {path}", soft_wrap=True)
