"""`dct scene`: the 3D scene of a run recorded without one, as a sidecar MCAP beside its log."""

from __future__ import annotations

import typer

from dct.cli.common import RunsDir, console, runs_dir_default, user_errors


def scene_command(
    run_id: str = typer.Argument(..., help="run id or unique prefix"),
    env: list[int] = typer.Option(
        None, "--env", min=0, help="an env of the run to draw (repeatable); default: the recipe's record.scene_envs (env 0)"
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    runs_dir: RunsDir = None,
) -> None:
    """Draw the 3D scene (/scene/env<e>, /tf) of a run's logged steps into runs/<id>/scene.mcap.

    For runs recorded without it (training runs, or record.scene: false). Open log.mcap and scene.mcap
    together in Foxglove (select both in Open local file): they share one clock. Eval runs record the
    scene in their log already. It draws env 0 (record.scene_envs), or the envs --env names."""
    from dct.analysis.loaders import run_recipe
    from dct.cli.progress import step_progress
    from dct.record.options import scene_painter
    from dct.record.sidecar import check_drawable, write_scene_sidecar
    from dct.registry import find_run

    with user_errors():
        run = find_run(runs_dir or runs_dir_default(), run_id)
        check_drawable(run.dir)  # before the progress bar: a refusal is one line
        recipe = run_recipe(run)
        if recipe is None:
            from dct.core.errors import InputError

            raise InputError(f"{run.id}: resolved.yaml cannot be read, so the vehicle length is unknown")
        with step_progress("scene", None, quiet) as advance:
            path, steps = write_scene_sidecar(run.dir, scene_painter(recipe, env or None), advance)
    console.print(f"scene: {steps:,} env steps -> {path} (open it in Foxglove together with the log)",
                  soft_wrap=True)
