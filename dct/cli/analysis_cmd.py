"""`dct heatmap` and `dct compare`: figures and tables derived from runs' log.mcap files."""

from __future__ import annotations

from pathlib import Path

import typer

from dct.analysis.compare import compare_table, extra_splits, split_view
from dct.analysis.heatmap import communication_frequency, heatmap_png, render_terminal
from dct.analysis.plots import metric_bars_png, traces_png
from dct.cli.common import RunsDir, console, err_console, runs_dir_default, user_errors
from dct.loaders import load_traces, run_label, traces_metrics
from dct.registry import find_run


def heatmap_command(
    run_id: str = typer.Argument(..., help="run id or unique prefix"),
    out: Path | None = typer.Option(None, "--out", help="PNG path (default: runs/<id>/figures/heatmap.png)"),
    runs_dir: RunsDir = None,
) -> None:
    """Communication heatmap: how often each receiver used each sender's information (from /comm/adjacency)."""
    with user_errors():
        run = find_run(runs_dir or runs_dir_default(), run_id)
        traces, note = load_traces(run)
        freq = communication_frequency(traces)
        path = heatmap_png(freq, out or run.dir / "figures" / "heatmap.png", title=f"Communication heatmap: {run_label(run)}")
    if note:
        err_console.print(f"[yellow]{note}[/]")
    console.print(render_terminal(freq))
    console.print(f"heatmap -> {path}")


def compare_command(
    run_ids: list[str] = typer.Argument(..., help="two or more run ids or unique prefixes"),
    out: Path | None = typer.Option(None, "--out", help="folder for bar charts and velocity/acceleration traces"),
    metric: list[str] | None = typer.Option(None, "--metric", help="metrics to tabulate (repeatable)"),
    runs_dir: RunsDir = None,
) -> None:
    """Per-CAV table (mean ± 95 % CI over episodes, best in bold) like the paper's Tables II/III."""
    from dct.cli.tables import TABLE_METRICS

    with user_errors():
        root = runs_dir or runs_dir_default()
        runs = [find_run(root, rid) for rid in run_ids]
        loaded = []
        for run in runs:
            traces, note = load_traces(run, topics=())
            if note:
                err_console.print(f"[yellow]{run.id}: {note}[/]")
            loaded.append((run, traces, traces_metrics(run, traces)))
        table_rows = [(run_label(run), m) for run, _, m in loaded]
        console.print(compare_table(table_rows, tuple(metric or TABLE_METRICS), title="dct compare"))
        for split in extra_splits(table_rows):
            rows = [(label, view) for label, m in table_rows if (view := split_view(m, split))]
            console.print(compare_table(rows, tuple(metric or TABLE_METRICS), title=f"dct compare · {split} split"))
        if out:
            out.mkdir(parents=True, exist_ok=True)
            metric_bars_png(table_rows, out / "metrics.png")
            first = [(run_label(run), traces[0]) for run, traces, _ in loaded if traces]
            traces_png(first, out / "traces.png")
            console.print(f"figures -> {out}/metrics.png, {out}/traces.png")


def curves_command(
    run_ids: list[str] = typer.Argument(..., help="training runs (ids or unique prefixes)"),
    out: Path | None = typer.Option(
        None, "--out", help="PNG path (default: runs/<first run>/figures/reward-curves.png)"
    ),
    label: list[str] = typer.Option(
        [], "--label", help="legend label of each run, in order (repeat once per run; default: name·suffix)"
    ),
    runs_dir: RunsDir = None,
) -> None:
    """Learning curves: episode return (mean over agents) versus training env steps, from /train/episode."""
    from dct.analysis.plots import reward_curve_data, reward_curve_png
    from dct.record.reader import read_run_logs

    if label and len(label) != len(run_ids):
        raise typer.BadParameter(f"given {len(label)} time(s) for {len(run_ids)} run(s)", param_hint="--label")
    with user_errors():
        root = runs_dir or runs_dir_default()
        curves = []
        for i, rid in enumerate(run_ids):
            run = find_run(root, rid)
            summaries = [m for _, m in read_run_logs(run.dir, topics=("/train/episode",)).messages.get(
                "/train/episode", [])]
            curves.append((label[i] if label else run_label(run), summaries))
        first = find_run(root, run_ids[0])
        path = reward_curve_png(curves, out or first.dir / "figures" / "reward-curves.png")
    for label, summaries in curves:
        steps, returns = reward_curve_data(summaries)
        if steps.size:
            k = max(1, steps.size // 10)
            console.print(f"{label}: {steps.size} episodes; mean return first {k}: {returns[:k].mean():.1f}, "
                          f"last {k}: {returns[-k:].mean():.1f} (at {int(steps[-1]):,} steps)")
    console.print(f"curves -> {path}")
