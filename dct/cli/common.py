"""What every CLI command shares: consoles, the error boundary, and the common options."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from dct.errors import DctError

console = Console()
err_console = Console(stderr=True)

RunsDir = Annotated[
    Path,
    typer.Option("--runs-dir", envvar="DCT_RUNS_DIR", help="experiment registry folder", show_default=True),
]
Overrides = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="override a recipe field, PATH=VALUE (VALUE is YAML; repeatable), e.g. --set channel.model=cv2x; "
        "--set algo=NAME switches to method NAME with its defaults, --set algo.kp=0.5 sets one field",
    ),
]


@contextlib.contextmanager
def user_errors():
    """Turn library errors into one red line on stderr and the error's exit code (never a traceback)."""
    try:
        yield
    except DctError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(exc.exit_code) from None
    except KeyboardInterrupt:
        err_console.print("[yellow]interrupted[/]")
        raise typer.Exit(130) from None


def runs_dir_default() -> Path:
    """The registry when --runs-dir is not given: the library's default ($DCT_RUNS_DIR, else ./runs)."""
    from dct.registry import default_runs_dir

    return default_runs_dir()


def resolve_source(recipe_file, run_id: str | None, overrides, runs_dir: Path, option: str):
    """Either a recipe file or a run to reuse (its resolved.yaml), never both: (recipe, text, run or None)."""
    from dct.errors import RecipeError
    from dct.recipe import load_recipe, load_recipe_dict, recipe_from_dict
    from dct.registry import find_run

    if (recipe_file is None) == (run_id is None):
        raise RecipeError(f"give either a RECIPE file or {option} ID")
    if run_id is None:
        return load_recipe(recipe_file, overrides), recipe_file.read_text(), None
    run = find_run(runs_dir, run_id)
    resolved = run.dir / "resolved.yaml"
    recipe = recipe_from_dict(load_recipe_dict(resolved, overrides), source=f"run {run.id}")
    return recipe, resolved.read_text(), run


def with_fcd(overrides, sumo_fcd) -> list[str] | None:
    """--sumo-fcd PATH is the override sim.sumo.fcd_path=PATH."""
    return overrides if sumo_fcd is None else [*(overrides or []), f"sim.sumo.fcd_path={sumo_fcd}"]


def torch_single_thread() -> None:
    """Torch threads from the free cores (dct.agents.threads): 1 beside a busy core, where intra-op threads
    make each update several times slower (measured)."""
    from dct.agents.threads import set_torch_threads

    set_torch_threads()
