"""`dct train`: train a learning recipe, or resume an interrupted run."""

from __future__ import annotations

import contextlib
from pathlib import Path

import typer

from dct.cli.common import (
    Overrides,
    RunsDir,
    check_kernel,
    console,
    resolve_source,
    runs_dir_default,
    torch_single_thread,
    user_errors,
    with_fcd,
)
from dct.core.errors import RecipeError


def train_command(
    recipe_file: Path | None = typer.Argument(None, help="recipe of a learning method (dct-marl, dec-marl, ...)"),
    resume: str | None = typer.Option(None, "--resume", help="continue this interrupted run (id or prefix)"),
    overrides: Overrides = None,
    sumo_fcd: Path | None = typer.Option(
        None, "--sumo-fcd", help="with sim.backend sumo: also write SUMO's floating-car data (FCD) to this file"
    ),
    max_steps: int | None = typer.Option(
        None, "--max-steps", help="stop after this many env steps in all (at least 1; default: train.total_steps)"
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar and no summary (nothing evaluated)"),
    no_eval: bool = typer.Option(
        False, "--no-eval", help="the end-of-training summary without its evaluations (times and paths only)"
    ),
    tensorboard: bool = typer.Option(
        False, "--tensorboard", help="also write the training scalars live as TensorBoard event files under "
        "runs/<id>/tensorboard (the tags of dct export --tensorboard); prints the tensorboard command to run",
    ),
    runs_dir: RunsDir = None,
) -> None:
    """Train; every env step, update and episode goes to runs/<id>/log.mcap, checkpoints as attachments.

    Ctrl-C (or SIGTERM) finishes the log, attaches a last checkpoint and marks the run `interrupted`;
    `dct train --resume ID` continues it in a new log segment, with the replay buffer it stopped with
    (runs/<id>/buffer.npz; empty after a kill, which writes none). One process writes a run at a time:
    a second --resume of a live run is refused, naming the live pid.

    A finished training ends with a summary: the final checkpoint's all-CAV mean S_i on the recipe's eval
    set and test split (a checkpoint eval, as `dct eval --run ID --checkpoint N` makes) beside tuned PATH
    CACC (the shipped gains tuned in the same setting) and lqr-cacc on the same episodes (the runs `dct
    yardsticks` caches, reused when present; evaluated on the numpy twin when not), the wall time, env steps/s
    and the paths of the run.
    """
    import time

    from dct.cli.progress import step_progress
    from dct.loops.train import steps_target, train
    from dct.loops.validate import check_recipe, check_training
    from dct.registry import ensure_root

    root = runs_dir or runs_dir_default()
    torch_single_thread()
    with user_errors():
        recipe, text, run = resolve_source(recipe_file, resume, with_fcd(overrides, sumo_fcd), root, "--resume")
        if run is not None and run.info.get("kind") != "train":
            raise RecipeError(f"run {run.id} is not a training run")
        check_recipe(recipe)
        check_training(recipe)
        check_kernel(recipe, quiet)
        ensure_root(root)
        total = steps_target(recipe, max_steps)
        steps = [0, 0]  # the first and the last env step this process trains

        def advance(n: int, **fields) -> None:
            steps[1] += n
            bar[0](n, **fields)

        with contextlib.ExitStack() as stack:
            bar = []

            def on_start(start: int) -> None:
                steps[:] = [start, start]
                # the bar appears once the run is this process's to write (a refusal prints only its line)
                if tensorboard:  # TensorBoard finds every run's runs/<id>/tensorboard under the registry
                    console.print(f"live view: tensorboard --logdir {root}", soft_wrap=True)
                bar.append(stack.enter_context(step_progress(f"train {recipe.name}", total, quiet)))
                if start:
                    bar[0](start)

            t0 = time.monotonic()
            result = train(recipe, root, recipe_text=text, resume=run, max_steps=max_steps, on_start=on_start,
                           progress=advance, tensorboard=tensorboard)
            wall_s = time.monotonic() - t0
        if not quiet:
            from dct.cli.train_summary import print_summary

            print_summary(result, recipe, root, steps=(steps[0], steps[1]), wall_s=wall_s, tensorboard=tensorboard,
                          evaluate=not no_eval)
    console.print(f"train run [bold]{result.id}[/] ({result.status}) -> {result.dir}")
    if result.status == "interrupted":
        console.print(f"continue with: dct train --resume {result.id}")
        raise typer.Exit(130)
