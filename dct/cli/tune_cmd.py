"""`dct tune`: tune a classical controller's gains with a seeded, resumable Optuna study."""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

import typer
from rich.table import Table

from dct.cli.common import Overrides, RunsDir, console, err_console, runs_dir_default, user_errors
from dct.core.errors import RecipeError

_DURATION = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*([smh]?)\s*$")


def parse_duration_s(text: str) -> float:
    """`90`, `90s`, `30m`, `2h` -> seconds."""
    m = _DURATION.match(text)
    if not m:
        raise typer.BadParameter(f"{text!r}: give seconds or a number with s, m or h (e.g. 30m)")
    return float(m.group(1)) * {"": 1, "s": 1, "m": 60, "h": 3600}[m.group(2)]


@contextlib.contextmanager
def trial_progress(total: int, done: int, quiet: bool):
    """Yields on_trial(report) for run_study; renders trials done, elapsed, ETA and the best so far."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    if quiet:
        yield lambda report: None
        return
    columns = [TextColumn("[bold]tune"), BarColumn(), MofNCompleteColumn(), TextColumn("trials"),
               TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(), TextColumn("{task.fields[info]}")]  # fmt: skip
    with Progress(*columns, console=err_console, refresh_per_second=4) as bar:
        task = bar.add_task("tune", total=total, completed=done, info="")

        def on_trial(report) -> None:
            best = (
                "—" if report.best_value is None else f"{report.best_value:.4f} (trial {report.best_number})"
            )
            bar.update(task, completed=report.done, info=f"best mean S_i {best}")

        yield on_trial


def tune_command(
    recipe_file: Path | None = typer.Argument(
        None, help="recipe of acc, path-cacc, ploeg-cacc, dwoc, dcacc, lqr-cacc or dmpc-cacc"
    ),
    resume: str | None = typer.Option(None, "--resume", help="continue this tuning study (run id or prefix)"),
    overrides: Overrides = None,
    trials: int | None = typer.Option(
        None, "--trials", min=1, help="trials in all, trial 0 (the default) included (default 64)"
    ),
    jobs: int = typer.Option(
        os.cpu_count() or 1, "--jobs", "-j", min=1, help="trials evaluated at once, one worker process each"
    ),
    time_budget: str | None = typer.Option(
        None, "--time-budget", help="start no trial after this long (e.g. 900, 30m, 2h)"
    ),
    episodes_per_profile: int = typer.Option(
        4, "--episodes-per-profile", min=1, help="random training windows per training profile, per trial"
    ),
    jerk_factor: float = typer.Option(
        1.2,
        "--jerk-factor",
        min=0.0,
        help="feasible: worst CAV's RMS jerk <= this x the default controller's",
    ),
    seed: int | None = typer.Option(
        None, "--seed", help="study seed (episodes and TPE) (default: the recipe's seed)"
    ),
    out: Path | None = typer.Option(
        None, "--out", help="where the tuned recipe goes (default: <recipe dir>/tuned/<recipe file>)"
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    runs_dir: RunsDir = None,
) -> None:
    """Tune every gain and weight of a classical controller on the recipe's TRAINING episodes.

    The yardsticks lqr-cacc and dmpc-cacc tune their cost weights' ratios (q_spacing stays 1), DMPC its
    horizon too, with the ACC fallback gains or the Kalman filter of the degraded mode they run.

    Objective: the mean S_i over CAVs on fixed episodes drawn from the recipe's training profiles (random
    windows, the recipe's channel; never its eval profiles). Feasible trials have no collision and a worst
    CAV RMS jerk within --jerk-factor x that of the recipe's own controller (trial 0). The seeded TPE study
    is kept in a registry run (study.db, trials.csv/json, importance.json, summary.json, best.yaml); Ctrl-C
    stops it and `dct tune --resume ID` continues. The best feasible trial is written as a recipe.
    """
    from dct.core.recipe import load_recipe
    from dct.tune.study import DEFAULT_TRIALS, TuneSettings, open_study_run, run_study, start_study

    budget_s = parse_duration_s(time_budget) if time_budget else None
    root = runs_dir or runs_dir_default()
    with user_errors():
        if (recipe_file is None) == (resume is None):
            raise RecipeError("give either a RECIPE file or --resume ID")
        if resume is not None:
            if overrides:
                raise RecipeError(
                    "--set does not apply to --resume: the study keeps the recipe it started with"
                )
            run, settings = open_study_run(root, resume)
            if trials is not None:
                settings.trials = trials
        else:
            recipe = load_recipe(recipe_file, overrides)
            settings = TuneSettings(
                algo=recipe.algo.name, trials=trials or DEFAULT_TRIALS, episodes_per_profile=episodes_per_profile,
                jerk_factor=jerk_factor, study_seed=recipe.seed if seed is None else seed,
                recipe_path=str(recipe_file), overrides=list(overrides or []),
            )  # fmt: skip
            run = start_study(recipe, recipe_file.read_text(), root, settings)
        console.print(f"tune run [bold]{run.id}[/] -> {run.dir}")
        done = _done_trials(run)
        try:
            with trial_progress(settings.trials, done, quiet) as on_trial:
                summary = run_study(run, settings, jobs=jobs, time_budget_s=budget_s, on_trial=on_trial)
        except KeyboardInterrupt:
            err_console.print(f"[yellow]interrupted[/]: continue with dct tune --resume {run.id}")
            raise typer.Exit(130) from None
        console.print(summary_table(summary))
        if summary["best"] is None:
            err_console.print("[yellow]no feasible trial: no tuned recipe written[/]")
            return
        path = out or _default_out(settings)
        if path is None:
            console.print(f"tuned recipe -> {run.dir / 'best.yaml'}")
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text((run.dir / "best.yaml").read_text())
        console.print(f"tuned recipe -> {path} (and {run.dir / 'best.yaml'})")


def _done_trials(run) -> int:
    path = run.dir / "summary.json"
    if not path.is_file():
        return 0
    import orjson

    return int(orjson.loads(path.read_bytes()).get("trials_finished", 0))


def _default_out(settings) -> Path | None:
    if not settings.recipe_path:
        return None
    src = Path(settings.recipe_path)
    return src.parent / "tuned" / src.name


def summary_table(summary: dict) -> Table:
    """Default (trial 0) beside the best feasible trial: objective, constraints, tuned values."""
    default, best = summary["default"] or {}, summary["best"] or {}
    bound = summary["constraints"]["max_cav_rms_jerk_mps3"]
    table = Table(title=f"dct tune {summary['algo']}: {summary['trials_finished']} trials, {summary['feasible']} feasible, "
                        f"{summary['episodes_per_trial']} training episodes each")  # fmt: skip
    table.add_column("")
    table.add_column("default (trial 0)", justify="right")
    table.add_column(f"best (trial {best.get('number', '—')})", justify="right")

    def num(row: dict, key: str, spec: str = ".4f") -> str:
        value = row.get(key)
        return "—" if value is None else f"{value:{spec}}"

    table.add_row("mean S_i ↓", num(default, "mean_s"), num(best, "mean_s"))
    table.add_row(
        "S_i per CAV",
        *(" ".join(f"{v:.3f}" for v in r.get("s_per_cav") or []) or "—" for r in (default, best)),
    )
    table.add_row(f"worst-CAV RMS jerk (≤ {bound:.3f}) m/s³" if bound else "worst-CAV RMS jerk m/s³",
                  num(default, "max_rms_jerk_mps3", ".3f"), num(best, "max_rms_jerk_mps3", ".3f"))  # fmt: skip
    table.add_row("collisions", num(default, "collisions", "d"), num(best, "collisions", "d"))
    for name in best.get("params") or default.get("params") or {}:
        table.add_row(
            name,
            str((default.get("params") or {}).get(name, "—")),
            str((best.get("params") or {}).get(name, "—")),
        )
    imp = summary.get("importance") or {}
    if imp.get("values"):
        top = ", ".join(f"{k} {v:.2f}" for k, v in list(imp["values"].items())[:4])
        table.caption = f"importance ({imp['method']}, {imp['trials']} feasible trials): {top}"
    return table
