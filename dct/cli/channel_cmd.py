"""`dct channel`: the V2V channel a recipe's platoon will live in (PDR, delays, per-hop loss, bursts)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from dct.cli.common import Dpi, Overrides, RunsDir, console, dump_json, runs_dir_default, user_errors

PDR_DISTANCES_M = (25, 50, 100, 200, 300, 500)


def channel_command(
    recipe_file: Path = typer.Argument(..., help="recipe whose channel section to measure"),
    overrides: Overrides = None,
    steps: int = typer.Option(600, help="steps to simulate (0.1 s each)"),
    envs: int = typer.Option(16, help="independent platoons (more = tighter estimates)"),
    speed: float = typer.Option(8.0, "--speed-mps", help="cruise speed of the platoon, m/s"),
    seed: int = typer.Option(0, help="channel seed"),
    out: Path | None = typer.Option(
        None, "--out", help="figure path; its suffix picks the format: .png, .pdf or .svg "
        "(default: runs/channel/<recipe name>.png; it is no run of its own)",
    ),
    dpi: Dpi = None,
    as_json: bool = typer.Option(False, "--json", help="print the report as JSON instead of the tables"),
    runs_dir: RunsDir = None,
) -> None:
    """Drive the recipe's channel with its platoon cruising at desired gaps (plus probe vehicles for the
    PDR curve) and report what a radio engineer checks before trusting results."""
    import dataclasses

    from dct.analysis.figures import figure_format
    from dct.analysis.plots import channel_png
    from dct.channel.report import channel_report
    from dct.core.recipe import load_recipe

    with user_errors():
        recipe = load_recipe(recipe_file, overrides)
        target = out or (runs_dir or runs_dir_default()) / "channel" / f"{recipe.name}.png"
        figure_format(target)
        rep = channel_report(recipe, steps=steps, seed=seed, n_envs=envs, speed_mps=speed)
        path = channel_png(rep, target, dpi=dpi,
                           title=f"{recipe.name}: {rep.model} channel, {rep.background_per_km:g} bg veh/km/lane")
    if as_json:
        dump_json({"recipe": recipe.name, **dataclasses.asdict(rep), "figure": str(path),
                   "pdr_at_m": {str(d): rep.pdr_at(d) for d in PDR_DISTANCES_M}})
        return
    head = Table(title=f"{recipe.name}: {rep.model} channel, platoon at {speed:g} m/s, gap {rep.gap_m:.1f} m")
    head.add_column("link")
    head.add_column("distance m", justify="right")
    head.add_column("loss %", justify="right")
    head.add_column("mean burst (steps)", justify="right")
    for k, (d, loss, burst) in enumerate(zip(rep.hop_distance_m, rep.hop_loss, rep.hop_burst_steps, strict=True)):
        head.add_row(f"{k + 1}-hop", f"{d:.1f}", f"{100 * loss:.1f}", f"{burst:.2f}")
    head.add_row("all", "", f"{100 * rep.loss_rate:.1f}", f"{rep.mean_burst_steps:.2f}", style="bold")
    console.print(head)
    pdr = Table(title="packet delivery ratio vs distance")
    for d in PDR_DISTANCES_M:
        pdr.add_column(f"{d} m", justify="right")
    pdr.add_row(*(f"{rep.pdr_at(d):.3f}" for d in PDR_DISTANCES_M))
    console.print(pdr)
    hist = Table(title=f"transmission delay: mean {rep.mean_delay_ms:.1f} ms")
    hist.add_column("delay ms")
    hist.add_column("share", justify="right")
    hist.add_column("")
    total = max(int(rep.delay_counts.sum()), 1)
    for lo, hi, c in zip(rep.delay_edges_ms[:-1], rep.delay_edges_ms[1:], rep.delay_counts, strict=True):
        if c:
            hist.add_row(f"{lo:.0f}-{hi:.0f}", f"{c / total:.3f}", "█" * int(round(40 * c / total)))
    console.print(hist)
    console.print(f"figure -> {path}")
