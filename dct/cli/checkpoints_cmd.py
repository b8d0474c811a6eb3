"""`dct checkpoints` (a training run's learning curve from its checkpoint evals) and the checkpoint-set
path of `dct eval --checkpoint all|FIRST:LAST`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich import box
from rich.table import Table
from rich.text import Text

from dct.cli.common import Dpi, RunsDir, console, dump_json, runs_dir_default, say_damage, user_errors

if TYPE_CHECKING:
    from dct.registry import Run

_DASH = "—"


def _num(x, spec: str = ".3f") -> str:
    return _DASH if x is None else format(x, spec)


def _wall(row: dict) -> str:
    if row["wall_s"] is None:
        return _DASH
    return f"{row['wall_s'] / 60:.1f}" + ("" if row["wall_from"] == "meta" else "*")


def curve_table(run: Run, rows: list[dict]) -> Table:
    """One line per checkpoint: wall time, S_i per set, and the worst over the sets of jerk, collisions,
    gap, TTC and the safety layer's share of cut commands."""
    from dct.analysis.checkpoint_curve import SETS, worst

    n_cavs = max((len(s["string_stability"]) for r in rows for s in r["sets"].values()), default=5)
    caption = (f"S_i: mean over CAV2–CAV{n_cavs} of each set's per-CAV means ({_DASH}: not evaluated); the other "
               "columns: the worst over the sets (jerk in m/s³). train = the recipe's eval profiles, stress = the stress leaders")
    if any(r["wall_from"] == "clock" for r in rows):
        caption += "; * wall time = checkpoint written minus the run's start"
    table = Table(title=f"{run.id}: checkpoint evals", caption=caption, box=box.SIMPLE_HEAD, pad_edge=False,
                  padding=(0, 0, 0, 1))
    for col in ("env\nsteps", "wall\nmin", *(f"S_i\n{s}" for s in SETS), "max RMS\njerk", "colli-\nsions",
                "min\ngap m", "min\nTTC s", "safety\ncut %"):
        table.add_column(col, justify="right", no_wrap=True)
    for r in rows:
        sets = r["sets"]
        collisions = [s["collisions"] for s in sets.values()]
        cut = worst(r, "safety_cut_share")
        table.add_row(
            f"{r['env_steps']:,}", _wall(r),
            *(_num(sets[s]["mean_s_i_from_cav2"]) if s in sets else _DASH for s in SETS),
            _num(worst(r, "max_rms_jerk_mps3"), ".2f"),
            Text(str(sum(collisions)), style="bold red" if any(collisions) else "") if sets else Text(_DASH),
            _num(worst(r, "min_gap_m", min), ".2f"), _num(worst(r, "min_ttc_s", min), ".2f"),
            _num(None if cut is None else 100 * cut, ".1f"),
        )
    return table


def print_curve(run: Run, rows: list[dict]) -> None:
    from dct.analysis.checkpoint_curve import collision_free_from

    console.print(curve_table(run, rows))
    evaluated = [r for r in rows if r["sets"]]
    clean = collision_free_from(rows)
    if not evaluated:
        said = "none evaluated yet: dct eval --run ID --checkpoint all"
    elif clean is None:
        said = f"{len(evaluated)} evaluated; the last of them ({evaluated[-1]['env_steps']:,} steps) had a collision"
    else:
        said = f"{len(evaluated)} evaluated; no evaluation collision from {clean:,} env steps on"
    console.print(f"{len(rows)} checkpoint(s), {said}")


def checkpoints_command(
    run_id: str = typer.Argument(..., help="training run id or unique prefix"),
    png: Path | None = typer.Option(
        None, "--png", help="also draw S_i and the max RMS jerk of each set vs env steps, wall time on the top "
        "axis, to this figure (.png, .pdf or .svg)"
    ),
    as_json: bool = typer.Option(False, "--json", help="print every row as JSON (per set and CAV) instead of the table"),
    dpi: Dpi = None,
    runs_dir: RunsDir = None,
) -> None:
    """A training run's learning curve from its checkpoint evals: one row per checkpoint of its log.

    The evals are the ones `dct eval --run ID --checkpoint all` (or FIRST:LAST) made: per checkpoint, the
    recipe's eval set with its test split, and the stress leaders. Where a checkpoint was evaluated more
    than once, the newest finished eval counts. Wall time is the training time the run recorded with the
    checkpoint, or for runs that did not record it, when the checkpoint was written after the run's start
    (as recorded, under whatever load the machine had; a resumed run's pauses included).
    """
    from dct.analysis.checkpoint_curve import curve_png, curve_rows
    from dct.analysis.figures import figure_format
    from dct.loops.checkpoint_evals import require_training_run
    from dct.registry import find_run

    with user_errors():
        if png is not None:
            figure_format(png)
        root = runs_dir or runs_dir_default()
        run = require_training_run(find_run(root, run_id))
        rows = curve_rows(root, run)
        figure = curve_png(rows, png, f"{run.id}: checkpoint evals", dpi) if png is not None else None
    if as_json:
        dump_json({"run": run.id, "rows": rows, "figure": str(figure) if figure else None})
        return
    print_curve(run, rows)
    if figure is not None:
        console.print(f"curve -> {figure}", soft_wrap=True)


def eval_checkpoint_set(
    run_id: str | None, selection, overrides, stress: bool, quiet: bool, runs_dir: Path, sumo_fcd: Path | None = None
) -> None:
    """`dct eval --run ID --checkpoint all|FIRST:LAST`: one eval run per selected checkpoint and set, then
    the curve table."""
    from dct.analysis.checkpoint_curve import curve_rows
    from dct.cli.common import resolve_source, torch_single_thread
    from dct.cli.progress import step_progress
    from dct.controllers.factory import build_controller
    from dct.core.errors import CheckpointError
    from dct.loops.checkpoint_evals import (
        checkpoint_eval_steps,
        eval_sets,
        evaluate_checkpoints,
        require_training_run,
        select_checkpoints,
    )
    from dct.loops.validate import check_recipe
    from dct.record.checkpoint import checkpoint_steps
    from dct.registry import ensure_root

    with user_errors():
        if run_id is None or sumo_fcd is not None:
            raise CheckpointError("--checkpoint all / FIRST:LAST needs --run ID, and no --sumo-fcd (one file per eval)")
        recipe, _, source = resolve_source(None, run_id, overrides, runs_dir, "--run")
        require_training_run(source)
        check_recipe(recipe)
        ensure_root(runs_dir)
        steps = select_checkpoints(source, checkpoint_steps(source), selection)
        sets = eval_sets(recipe, stress)
        torch_single_thread()
        damage: list[str] = []

        def make(r, step):
            controller = build_controller(r, source, step)
            damage.extend(getattr(controller, "source_damage", []))
            return controller

        total = checkpoint_eval_steps(sets, len(steps))
        with step_progress(f"eval {len(steps)} checkpoints", total, quiet) as advance:
            done: list[str] = []
            evaluate_checkpoints(
                source, steps, sets, runs_dir, make, progress=advance,
                on_start=lambda step, name: advance(0, info=f"{step:,} {name}"),
                on_done=lambda step, name, run: done.append(f"{step:,} {name}: {run.id}"),
            )
        say_damage(damage[-1:])  # one source run: its newest note says what its log lost
        rows = curve_rows(runs_dir, source)
    if not quiet:
        print_curve(source, rows)
    console.print(f"{len(done)} eval run(s) of {source.id}: " + "; ".join(done), soft_wrap=True)

