"""`dct eval`: evaluate a classical controller from a recipe, or a trained run's checkpoint."""

from __future__ import annotations

from pathlib import Path

import typer

from dct.cli.common import (
    Overrides,
    RunsDir,
    console,
    resolve_source,
    runs_dir_default,
    torch_single_thread,
    user_errors,
    with_fcd,
)
from dct.cli.progress import step_progress
from dct.cli.tables import metrics_table, read_metrics
from dct.evaluate import evaluate, total_eval_steps
from dct.registry import find_run
from dct.validate import check_recipe


def eval_command(
    recipe_file: Path | None = typer.Argument(None, help="recipe of a non-learning controller"),
    run: str | None = typer.Option(None, "--run", help="evaluate this run (id or unique prefix)"),
    checkpoint: int | None = typer.Option(None, "--checkpoint", help="checkpoint step (default: the last)"),
    overrides: Overrides = None,
    sumo_fcd: Path | None = typer.Option(
        None, "--sumo-fcd", help="with sim.backend sumo: also write SUMO's floating-car data (FCD) to this file"
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar and no table"),
    runs_dir: RunsDir = None,
) -> None:
    """Evaluate every eval profile x seed of a recipe; every step goes to a new eval run's log.mcap.

    With --run, the run's resolved recipe is reused (with --set overrides, e.g.
    --set 'eval.profiles=[my_leader.csv]'), and a trained run's policy is taken from its checkpoint.
    """
    runs_dir = runs_dir or runs_dir_default()
    with user_errors():
        recipe, text, source = resolve_source(recipe_file, run, with_fcd(overrides, sumo_fcd), runs_dir, "--run")
        parent = source.id if source else None
        check_recipe(recipe)
        controller = build_controller(recipe, runs_dir, parent, checkpoint)
        with step_progress(f"eval {recipe.name}", total_eval_steps(recipe), quiet) as advance:
            result = evaluate(recipe, runs_dir, controller, recipe_text=text, parent=parent, progress=advance)
    if not quiet:
        console.print(metrics_table(result, read_metrics(result)))
    console.print(f"eval run [bold]{result.id}[/] -> {result.dir}")


def build_controller(recipe, runs_dir, parent_id, checkpoint):
    """A classical controller, or the trained policy of `parent_id` for learning recipes."""
    from dct.controllers.factory import build_controller as build

    if recipe.is_learning and parent_id is not None:
        torch_single_thread()
    source = find_run(runs_dir, parent_id) if recipe.is_learning and parent_id is not None else None
    return build(recipe, source, checkpoint)
