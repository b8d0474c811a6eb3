"""`dct heatmap`, `dct compare` and `dct curves`: figures and tables derived from runs' log.mcap files."""

from __future__ import annotations

from pathlib import Path

import typer

from dct.cli.common import (
    Dpi,
    FigureFormat,
    IncludePartial,
    MetricName,
    RunsDir,
    StatName,
    console,
    dump_json,
    runs_dir_default,
    say_damage,
    user_errors,
)

FIGURE_OUT = "figure path; its suffix picks the format: .png, .pdf or .svg"


def heatmap_command(
    run_id: str = typer.Argument(..., help="run id or unique prefix"),
    out: Path | None = typer.Option(None, "--out", help=f"{FIGURE_OUT} (default: runs/<id>/figures/heatmap.png)"),
    include_partial: IncludePartial = False,
    dpi: Dpi = None,
    as_json: bool = typer.Option(False, "--json", help="print the frequency matrix as JSON instead of the table"),
    runs_dir: RunsDir = None,
) -> None:
    """Communication heatmap: how often each receiver used each sender's information (from /comm/adjacency)."""
    from dct.analysis.figures import figure_format
    from dct.analysis.heatmap import communication_frequency, heatmap_png, render_terminal, vehicle_labels
    from dct.analysis.loaders import load_traces, run_label
    from dct.registry import find_run

    with user_errors():
        run = find_run(runs_dir or runs_dir_default(), run_id)
        target = out or run.dir / "figures" / "heatmap.png"
        figure_format(target)
        traces, damage = load_traces(run, include_partial=include_partial)
        say_damage([damage])
        freq = communication_frequency(traces)
        path = heatmap_png(freq, target, title=f"Communication heatmap: {run_label(run)}", dpi=dpi)
    if as_json:
        labels = vehicle_labels(freq.shape[0])
        dump_json({"run": run.id, "vehicles": labels, "episodes": len(traces), "figure": str(path),
                   "frequency": {"layout": "frequency[sender][receiver]; null: the leader is not an agent",
                                 "values": freq}})
        return
    console.print(render_terminal(freq))
    console.print(f"heatmap -> {path}", soft_wrap=True)


def compare_command(
    run_ids: list[str] = typer.Argument(..., help="two or more run ids or unique prefixes"),
    out: Path | None = typer.Option(None, "--out", help="folder for bar charts and velocity/acceleration traces"),
    metric: list[MetricName] | None = typer.Option(
        None, "--metric", show_choices=False,
        help=f"metric to tabulate (repeatable), one of: {', '.join(m.value for m in MetricName)}; "
        "default: string_stability, comfort, rms_spacing_error_m, min_gap_m, rms_jerk_mps3, collisions "
        "(and safety_intervention_rate when a run had the safety layer on)",
    ),
    stat: StatName = typer.Option("mean", "--stat", help="aggregate in the cells: mean (over seeds) or iqm"),
    no_group: bool = typer.Option(
        False, "--no-group", help="one method per run, even for runs of one recipe that differ only in seed"
    ),
    include_partial: IncludePartial = False,
    figure_fmt: FigureFormat = typer.Option(FigureFormat.png, "--figure-format", help="format of the --out figures"),
    dpi: Dpi = None,
    as_json: bool = typer.Option(False, "--json", help="print the tables' numbers as JSON"),
    runs_dir: RunsDir = None,
) -> None:
    """Per-CAV table like the paper's Tables II/III, with seed-level statistics.

    Runs whose resolved recipes differ only in `seed` are one method: each seed is reduced to its mean over
    episodes first, then the cells show the mean (or --stat iqm) over seeds with a 95 % stratified
    bootstrap CI (seeds resampled within each eval profile). A method with one seed resamples its episodes
    instead, and its row says "ep.". Bold marks the best method only where its CI clears every other's.
    The first table puts each method's training profiles and test split side by side (mean S_i over
    CAV2–5, worst RMS jerk, min gap and TTC, collisions, safety cut share); the per-CAV tables follow, and
    one gives the probability that each method improves on each other on S_i.
    """
    from dct.analysis.compare import (
        extra_splits,
        group_methods,
        headline_view,
        improvement_data,
        improvement_table,
        method_entries,
        seed_compare_data,
        seed_compare_table,
        split_view,
        view_methods,
    )
    from dct.analysis.loaders import load_traces, traces_metrics
    from dct.analysis.plots import episode_caption, metric_bars_png, traces_png
    from dct.analysis.run_names import unique_titles
    from dct.analysis.summary import split_methods, summary_data, summary_table
    from dct.cli.tables import table_metrics
    from dct.registry import find_run

    with user_errors():
        root = runs_dir or runs_dir_default()
        runs = [find_run(root, rid) for rid in run_ids]
        loaded, damages = [], []
        for run in runs:
            traces, damage = load_traces(run, topics=(), include_partial=include_partial)
            damages.append(damage)
            loaded.append((run, traces, traces_metrics(run, traces)))
        say_damage(damages)
        # each resolved.yaml is parsed once and the methods grouped once; every split views the same methods
        entries = method_entries([(run, m) for run, _, m in loaded])
        titles = unique_titles([run for run, _, _ in loaded])  # one per run: --no-group rows, figure legends
        if no_group:
            entries = [(title, None, payload) for title, (_, _, payload) in zip(titles, entries, strict=True)]
        grouped = group_methods(entries)
        methods = view_methods(grouped, headline_view)
        names = tuple(m.value for m in metric) if metric else table_metrics([m for _, _, m in loaded])
        data = seed_compare_data(methods, names, stat.value)
        improvement = (improvement_data(methods, "string_stability")
                       if len(methods) > 1 and "string_stability" in names else None)
        # every split besides the headline (the test split: leaders never trained on) gets its own table
        split_data = {
            split: seed_compare_data(view_methods(grouped, lambda m, s=split: split_view(m, s)), names, stat.value)
            for split in extra_splits([(title, m) for title, (_, _, m) in zip(titles, loaded, strict=True)])
        }
        summary = summary_data(split_methods(grouped), stat=stat.value)
        figures, first = [], []
        if out:
            table_rows = [(title, m) for title, (_, _, m) in zip(titles, loaded, strict=True)]
            out.mkdir(parents=True, exist_ok=True)
            figures.append(metric_bars_png(table_rows, out / f"metrics.{figure_fmt.value}", dpi=dpi))
            first = [(title, traces[0]) for title, (_, traces, _) in zip(titles, loaded, strict=True) if traces]
            figures.append(traces_png(first, out / f"traces.{figure_fmt.value}", dpi=dpi))
    if as_json:
        dump_json({**data, "run_ids": [run.id for run in runs], "improvement": improvement,
                   "splits": split_data, "summary": summary, "figures": [str(p) for p in figures]})
        return
    console.print(summary_table(summary, title="dct compare · training profiles and test split side by side",
                                width=console.width))
    console.print(seed_compare_table(data, title="dct compare", width=console.width))
    if improvement is not None:
        console.print(improvement_table(improvement))
    for split, split_table in split_data.items():
        console.print(seed_compare_table(split_table, title=f"dct compare · {split} split (leaders never trained on)",
                                         width=console.width))  # fmt: skip
    if figures:
        shown = "; ".join(f"{label}: {episode_caption(tr)}" for label, tr in first)
        console.print(f"figures -> {', '.join(str(p) for p in figures)} (traces of {shown})", soft_wrap=True)


def curves_command(
    run_ids: list[str] = typer.Argument(..., help="training runs (ids or unique prefixes)"),
    out: Path | None = typer.Option(
        None, "--out", help=f"{FIGURE_OUT} (default: runs/<first run>/figures/reward-curves.png)"
    ),
    label: list[str] = typer.Option(
        [], "--label", help="legend label of each run, in order (repeat once per run; default: its method, "
        "seed, steps and channel, with the recipe or id appended where two would read the same)"
    ),
    dpi: Dpi = None,
    runs_dir: RunsDir = None,
) -> None:
    """Learning curves: episode return (mean over agents) versus training env steps, from /train/episode."""
    from dct.analysis.figures import figure_format
    from dct.analysis.plots import reward_curve_data, reward_curve_png
    from dct.analysis.run_names import unique_titles
    from dct.record.reader import read_run_logs
    from dct.registry import find_run

    if label and len(label) != len(run_ids):
        raise typer.BadParameter(f"given {len(label)} time(s) for {len(run_ids)} run(s)", param_hint="--label")
    with user_errors():
        if out is not None:
            figure_format(out)
        root = runs_dir or runs_dir_default()
        curves, damages = [], []
        runs = [find_run(root, rid) for rid in run_ids]
        titles = label or unique_titles(runs)
        for i, run in enumerate(runs):
            log = read_run_logs(run.dir, topics=("/train/episode",))
            damages.append(f"run {run.id}: {log.recovered} ({log.bytes_unread:,} bytes unreadable; only the "
                           "episodes logged before the damage are drawn)" if log.recovered else None)
            summaries = [m for _, m in log.messages.get("/train/episode", [])]
            curves.append((titles[i], summaries))
        say_damage(damages)
        path = reward_curve_png(curves, out or runs[0].dir / "figures" / "reward-curves.png", dpi=dpi)
    for label, summaries in curves:
        steps, returns = reward_curve_data(summaries)
        if steps.size:
            k = max(1, steps.size // 10)
            console.print(f"{label}: {steps.size} episodes; mean return first {k}: {returns[:k].mean():.1f}, "
                          f"last {k}: {returns[-k:].mean():.1f} (at {int(steps[-1]):,} steps)")
    console.print(f"curves -> {path}")
