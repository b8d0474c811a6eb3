"""`dct sweep` (a grid of runs, local processes or Ray, resumable) and `dct report` (Markdown + PNG)."""

from __future__ import annotations

import shlex
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.markup import escape

from dct.cli.common import Overrides, RunsDir, console, err_console, runs_dir_default, say_damage, user_errors
from dct.core.errors import DctError, RecipeError

if TYPE_CHECKING:
    from rich.progress import Progress


class RichSweepDisplay:
    """One progress line per running cell (with the node it runs on) plus a total line, on stderr."""

    def __init__(self, progress: Progress, total_cells: int, done_cells: int):
        self.progress = progress
        self.total = progress.add_task("[bold]cells done", total=total_cells, completed=done_cells, info="")
        self.tasks: dict[str, int] = {}
        self.nodes: dict[str, str] = {}

    def job_placed(self, job_id: str, node: str) -> None:
        self.nodes[job_id] = node

    def job_started(self, job_id: str, label: str, total: int) -> None:
        node = self.nodes.get(job_id)
        label = escape(f"{label} @ {node}" if node else label)
        self.tasks[job_id] = self.progress.add_task(label, total=max(total, 1), info="")

    def job_advanced(self, job_id: str, n: int, info: str | None) -> None:
        if job_id in self.tasks:
            fields = {"info": info} if info is not None else {}
            self.progress.update(self.tasks[job_id], advance=n, **fields)

    def job_finished(self, job_id: str, status: str) -> None:
        task = self.tasks.pop(job_id, None)
        node = self.nodes.pop(job_id, None)
        if task is not None:
            self.progress.remove_task(task)
        style = {"done": "green", "failed": "red"}.get(status, "yellow")
        where = f" @ {node}" if node else ""
        self.progress.console.print(f"[{style}]{status:>11}[/] {escape(job_id + where)}", highlight=False)
        if job_id.startswith("eval:") and status == "done":
            self.progress.advance(self.total)


def _command(*parts: tuple[str, object]) -> str:
    """The command line a user would type for these options (recorded at the top of reports)."""
    words = ["dct"]
    for flag, value in parts:
        for v in value if isinstance(value, list | tuple) else [value]:
            if v is None or v is False:
                continue
            words += [flag] if v is True else ([str(v)] if flag == "" else [flag, str(v)])
    return " ".join(shlex.quote(w) for w in words)


def _runs_dir_part(runs_dir: Path | None) -> tuple[str, object]:
    return ("--runs-dir", runs_dir if runs_dir is not None and str(runs_dir) != "runs" else None)


def _progress() -> Progress:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn("{task.description}"), BarColumn(bar_width=24), MofNCompleteColumn(), TimeElapsedColumn(),
        TextColumn("{task.fields[info]}"), console=err_console, refresh_per_second=4,
    )


def sweep_command(
    sweep_file: Path | None = typer.Argument(None, help="sweep file (recipes/sweeps/*.yaml)"),
    resume: str | None = typer.Option(None, "--resume", help="continue this sweep (id or unique prefix)"),
    jobs: int | None = typer.Option(None, "--jobs", "-j", min=1, help="cells at once (default: cores / Ray CPUs)"),
    threads: int = typer.Option(1, "--threads", min=1, help="torch threads per cell, and the CPUs each Ray cell asks for (the nets are small; extra threads stall beside other work)"),
    ray: str | None = typer.Option(
        None, "--ray", help="run cells as Ray tasks: 'auto', a cluster address, or 'local' to start one here"
    ),
    ray_storage: str = typer.Option(
        "auto", "--ray-storage",
        help="with --ray, where cells write their runs: 'ship' (on their node, each run shipped home into "
        "the runs dir when it ends, training checkpoints as they are written), 'shared' (the runs dir is "
        "mounted at the same path on every node), 'auto' (shared for --ray local, else ship)",
    ),
    retries: int = typer.Option(
        2, "--retries", min=0, help="with --ray, times a cell is run again when its node is lost"
    ),
    overrides: Overrides = None,
    axes: list[str] | None = typer.Option(
        None, "--axis",
        help="run part of the sweep file's grid: AXIS=[VALUES] replaces the values of one of its axes or "
        "eval_axes (repeatable), e.g. --axis seed=[1,2] --axis algo=[dct-marl]",
    ),
    trained_from: str | None = typer.Option(
        None, "--trained-from",
        help="reuse this sweep's finished training runs where the recipe is the same; 'policies' (or a "
        "folder of policy folders) reuses the shipped policies (`dct policies`) of such trainings instead: "
        "a sweep survives a lost registry through the policies it shipped",
    ),
    no_train: bool = typer.Option(
        False, "--no-train", help="run only the cells that need no training (classical controllers, oracles, "
        "learners already trained); the other cells stay pending and `dct sweep --resume ID` runs them"
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress display"),
    dry_run: bool = typer.Option(
        False, "--dry-run", help="validate the sweep file and every cell's recipes, list the cells, run and "
        "write nothing"
    ),
    runs_dir: RunsDir = None,
) -> None:
    """Run every cell of a sweep (methods x seeds x conditions); each cell is an ordinary run tagged
    with the sweep id. --set overrides apply to every cell. Ctrl-C / SIGTERM stops the running cells
    (their logs finished, status interrupted); `dct sweep --resume ID` runs what is left.
    """
    from dct.sweep import create_sweep, open_sweep, run_sweep
    from dct.sweep.home import STORAGES, describe_storage, storage_mode
    from dct.sweep.runner import TRAINING_PENDING

    root = runs_dir or runs_dir_default()
    command = _command(("", "sweep"), ("", sweep_file), ("--resume", resume), ("--jobs", jobs), ("--ray", ray),
                       ("--ray-storage", None if ray_storage == "auto" else ray_storage),
                       ("--set", overrides or []), ("--axis", axes or []), ("--trained-from", trained_from),
                       ("--no-train", no_train), _runs_dir_part(runs_dir))
    with user_errors():
        if (sweep_file is None) == (resume is None):
            raise RecipeError("give either a SWEEP file or --resume ID")
        if ray_storage not in STORAGES:
            raise RecipeError(f"--ray-storage {ray_storage!r}: choose one of {', '.join(STORAGES)}")
        if ray is None and ray_storage != "auto":
            raise RecipeError("--ray-storage needs --ray (local processes write into the runs dir)")
        if ray is not None:
            from dct.sweep.backends import require_ray

            require_ray()  # before the sweep is created: without Ray nothing is written
            from dct.sweep.backends import check_ray_token

            check_ray_token(ray)  # and a missing or refused token writes nothing either
        if dry_run:
            if sweep_file is None:
                raise RecipeError("--dry-run checks a SWEEP file (not --resume)")
            _dry_run(sweep_file, overrides, axes)
            return
        if resume is not None:
            if overrides or axes or trained_from:
                raise RecipeError("--set, --axis and --trained-from are fixed when a sweep is created, not on --resume")
            state = open_sweep(root, resume)
        else:
            state = create_sweep(sweep_file, root, overrides, trained_from, axes)
        counts = state.counts()
        console.print(
            f"sweep [bold]{state.id}[/]: {len(state.cells)} cell(s), {counts.get('done', 0)} done "
            f"-> {state.dir}", highlight=False,
        )
        console.print(describe_storage(storage_mode(ray, ray_storage), root), highlight=False)
        learning = [g for g in state.groups.values() if g.get("learning")]
        if trained_from and learning and resume is None:
            reused = [g["reused_from"] for g in learning if g.get("reused_from") and not g.get("start_from")]
            going_on = [g["reused_from"] for g in learning if g.get("start_from")]
            console.print(f"trainings: {len(reused)} of {len(learning)} reused, {len(going_on)} continued "
                          f"({', '.join(reused + going_on) or 'none matched'})", highlight=False)  # fmt: skip
            for why in state.skipped_policies:
                err_console.print(f"[yellow]skipped[/] unreadable policy {why}", highlight=False)
        options = {"jobs": jobs, "ray_address": ray, "command": command, "threads": threads,
                   "storage": ray_storage, "retries": retries, "train": not no_train}  # fmt: skip
        try:
            if quiet:
                state = run_sweep(state, root, **options)
            else:
                with _progress() as progress:
                    display = RichSweepDisplay(progress, len(state.cells), counts.get("done", 0))
                    state = run_sweep(state, root, display=display, **options)
        except DctError:
            if resume is None and all(c["status"] == "pending" for c in state.cells):
                shutil.rmtree(state.dir, ignore_errors=True)  # nothing ran: leave no empty sweep behind
            raise
    counts = state.counts()
    summary = ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
    console.print(f"sweep [bold]{state.id}[/] {state.data['status']}: {summary}")
    for cell in state.cells:
        if cell["status"] == "failed":
            err_console.print(f"[red]failed[/] {cell['key']}: {cell.get('error')}", highlight=False)
    if state.data["status"] in ("done", TRAINING_PENDING):
        if state.data["status"] == TRAINING_PENDING:
            console.print(f"trainings left: dct sweep --resume {state.id}")
        console.print(f"report with: dct report {state.id} --out docs/results/{state.spec.name}")
        return
    console.print(f"continue with: dct sweep --resume {state.id}")
    raise typer.Exit(130 if state.data["status"] == "interrupted" else 1)


def _dry_run(sweep_file: Path, overrides: list[str] | None, axes: list[str] | None) -> None:
    """Every cell of the file validated (as `dct sweep` does before creating anything) and listed."""
    from rich.table import Table

    from dct.core.recipe import recipe_from_dict
    from dct.sweep import cell_recipes, expand_cells, load_sweep_file
    from dct.sweep.cells import validate_cells

    spec, base, _ = load_sweep_file(sweep_file, overrides, axes)
    learning = validate_cells(spec, base)
    table = Table(title=f"sweep {spec.name}: {len(expand_cells(spec))} cell(s), "
                        f"{sum(learning.values())} training(s) (dry run: nothing ran)")  # fmt: skip
    for col in ("cell", "recipe name", "trains", "train steps"):
        table.add_column(col, overflow="fold")
    for cell in expand_cells(spec):
        train = recipe_from_dict(cell_recipes(spec, base, cell)[0], source=cell.key)
        learns = learning[cell.group]
        table.add_row(cell.key, train.name, "yes" if learns else "no", f"{train.train.total_steps:,}" if learns else "-")
    console.print(table)


def report_command(
    sweep_ids: list[str] = typer.Argument(..., help="one or more sweep ids or unique prefixes"),
    out: Path = typer.Option(..., "--out", help="folder for README.md and the PNG figures"),
    stress: bool = typer.Option(
        False, "--stress", help="also run every method on the stress suite (safety layer on and off) and tabulate it"
    ),
    runs_dir: RunsDir = None,
) -> None:
    """Markdown + PNG report of sweeps: the paper's Tables II/III, seed-level statistics, reward curves,
    traces, comparison figure, communication heatmap, decision time, the robustness grid and, with
    --stress, the stress suite."""
    from dct.report import write_report

    root = runs_dir or runs_dir_default()
    command = _command(("", "report"), ("", list(sweep_ids)), ("--out", out), ("--stress", stress),
                       _runs_dir_part(runs_dir))  # fmt: skip
    damage: list[str] = []
    with user_errors():
        path = write_report(sweep_ids, root, out, command=command, stress=stress, damage=damage)
    say_damage(damage)
    console.print(f"report -> {path}")
