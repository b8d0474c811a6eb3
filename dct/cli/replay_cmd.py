"""`dct replay`: write a run's logged episodes as SUMO inputs and optionally watch them in sumo-gui."""

from __future__ import annotations

import subprocess
from pathlib import Path

import typer
from rich.table import Table

from dct.cli.common import RunsDir, console, runs_dir_default, say_damage, say_error, user_errors

MAX_ROADS = 8


def replay_command(
    run_id: str = typer.Argument(..., help="run id or unique prefix (any backend: the replay comes from log.mcap)"),
    gui: bool = typer.Option(False, "--gui", help="start sumo-gui on the replay (needs a display)"),
    env: int | None = typer.Option(None, "--env", help="only episodes of this env index"),
    episode: int | None = typer.Option(None, "--episode", help="only this episode number (per env)"),
    limit: int = typer.Option(MAX_ROADS, "--limit", min=1, help="at most this many episodes, one road each"),
    out: Path | None = typer.Option(None, "--out", help="folder for the SUMO files (default: runs/<id>/replay)"),
    runs_dir: RunsDir = None,
) -> None:
    """Watch logged episodes in SUMO (sumo-gui), whatever backend the run used.

    Writes a network, vehicle types, floating-car data made from log.mcap and replay.sumocfg (SUMO's
    fcd-replay device moves the vehicles): one road per episode, side by side, every episode starting at
    time 0. Without --gui, it prints the sumo-gui command to run where there is a screen."""
    from dct.analysis.loaders import load_traces, run_recipe
    from dct.registry import find_run
    from dct.sim.replay import ReplayError, check_display, sumo_command, sumo_env, write_replay

    with user_errors():
        if gui:
            check_display()  # before the work: a missing display is the likeliest failure
        run = find_run(runs_dir or runs_dir_default(), run_id)
        traces, note = load_traces(run, topics=())
        chosen = [tr for tr in traces if (env is None or tr.env == env) and (episode is None or tr.episode == episode)]
        if not chosen:
            raise ReplayError(f"run {run.id} logged no episode with env={env} episode={episode}")
        files = write_replay(chosen[:limit], out or run.dir / "replay", run_recipe(run))
        command = sumo_command(files.config, gui)
    say_damage([note])
    table = Table(title=f"{run.id}: replay roads ({len(files.roads)} of {len(chosen)} episode(s))")
    for col in ("road", "vehicles", "env", "episode", "profile", "steps"):
        table.add_column(col)
    for r in files.roads:
        table.add_row(str(r.road), f"p{r.road}.0 (leader) .. p{r.road}.{chosen[r.road].n_vehicles - 1}",
                      str(r.env), str(r.episode), r.profile or "", str(r.steps))
    console.print(table)
    console.print(f"replay -> {files.config}", soft_wrap=True)
    if not gui:
        console.print(f"watch it: dct replay {run.id} --gui (or sumo-gui -c {files.config})", soft_wrap=True)
        return
    done = subprocess.run(command, check=False, env=sumo_env())
    if done.returncode != 0:
        say_error(f"sumo-gui exited {done.returncode}")
        raise typer.Exit(1)
