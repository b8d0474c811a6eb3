"""`dct stress`: judge a controller (recipe or trained run) on the stress suite, safety layer on and off."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from dct.cli.common import Overrides, RunsDir, choices, console, resolve_source, runs_dir_default, user_errors
from dct.stress import STRESS_CONDITIONS

SAFETY_CHOICES = {"both": (True, False), "on": (True,), "off": (False,)}
StressCondition = choices("StressCondition", STRESS_CONDITIONS)
SafetySwitch = choices("SafetySwitch", SAFETY_CHOICES)


def _cell(x: float | None, spec: str) -> str:
    return "—" if x is None else f"{x:{spec}}"


def stress_table(rows: list[dict]) -> Table:
    """One line per (condition, safety): collisions (collided episodes), worst min gap / TTC, share of steps cut."""
    methods = sorted({r["method"] for r in rows})
    table = Table(title=f"dct stress: {', '.join(methods)}")
    for col in ("condition", "safety", "episodes", "collisions", "min gap m", "min TTC s", "cut %"):
        table.add_column(col, justify="left" if col in ("condition", "safety") else "right", no_wrap=True)
    for r in rows:
        table.add_row(
            r["condition"] if len(methods) == 1 else f"{r['method']} {r['condition']}",
            "on" if r["safety"] else "off", str(r["episodes"]), f"{r['collisions']} ({r['collided_episodes']})",
            _cell(r["min_gap_m"], ".2f"), _cell(r["min_ttc_s"], ".2f"), _cell(r["intervention_pct"], ".2f"),
            style="red" if r["collisions"] else "",
        )
    return table


def stress_command(
    recipe_file: Path | None = typer.Argument(None, help="recipe of a classical controller"),
    run: str | None = typer.Option(None, "--run", help="a trained run (id or unique prefix): its policy"),
    checkpoint: int | None = typer.Option(None, "--checkpoint", help="checkpoint step (default: the last)"),
    overrides: Overrides = None,
    condition: list[StressCondition] | None = typer.Option(
        None, "--condition", help="stress conditions to run (repeatable; default: all)"
    ),
    leader: list[str] | None = typer.Option(
        None, "--leader", help="leaders to drive behind (repeatable; default: the stress leaders and the recipe's eval leaders)"
    ),
    seed: list[int] | None = typer.Option(None, "--seed", help="channel seeds (repeatable; default 0)"),
    safety: SafetySwitch = typer.Option("both", "--safety", help="safety layer: both, on or off"),
    out: Path | None = typer.Option(None, "--out", help="also write the rows as JSON here"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    runs_dir: RunsDir = None,
) -> None:
    """Emergency brakes at -3 m/s² (20->0, 20->2, 30->0), stop-and-go from 0 and highway waves, plus the
    recipe's eval leaders, each under: the recipe's channel, a blackout (100 % loss), 60 % bursty loss with
    300 ms extra delay, and an 8 s outage over the brake (stale, then sudden data). Nothing is registered."""
    import orjson

    from dct.cli.eval_cmd import build_controller
    from dct.cli.progress import step_progress
    from dct.stress import stress_rows, stress_steps

    runs_dir = runs_dir or runs_dir_default()
    with user_errors():
        recipe, _, source = resolve_source(recipe_file, run, overrides, runs_dir, "--run")
        conditions = tuple(c.value for c in condition) if condition else tuple(STRESS_CONDITIONS)
        parent = source.id if source else None
        seeds = tuple(seed or (0,))
        switch = SAFETY_CHOICES[safety.value]
        total = stress_steps(recipe, conditions, switch, leader, seeds)
        with step_progress(f"stress {recipe.name}", total, quiet) as advance:
            rows = stress_rows(
                recipe, lambda r: build_controller(r, runs_dir, parent, checkpoint), conditions=conditions,
                safety=switch, leaders=leader, seeds=seeds, progress=advance,
            )
    console.print(stress_table(rows))
    if out:
        out.write_bytes(orjson.dumps(rows, option=orjson.OPT_INDENT_2))
        console.print(f"rows -> {out}")
