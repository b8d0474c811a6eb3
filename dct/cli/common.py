"""What every CLI command shares: consoles, the error boundary, and the common options."""

from __future__ import annotations

import contextlib
import enum
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.text import Text

from dct.core.errors import DctError, InputError
from dct.core.textfile import read_text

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


def say_error(message: str) -> None:
    """One red line on stderr; the message is printed as text (a `[x]` in it is not rich markup)."""
    err_console.print(Text.assemble(("error: ", "bold red"), str(message)), highlight=False, soft_wrap=True)


def say_warning(message: str) -> None:
    """One yellow line on stderr, printed as text."""
    err_console.print(Text(f"warning: {message}", style="yellow"), highlight=False, soft_wrap=True)


def check_kernel(recipe, quiet: bool = False) -> None:
    """sim.kernel, before any run is written: an explicit numba that does not import is one line (exit 2);
    the default without numba runs the numpy reference and says so once (the same numbers, slower)."""
    from dct.channel.kernel import NUMPY, resolve_kernel

    if resolve_kernel(recipe.sim.kernel) == NUMPY and recipe.sim.kernel is None and not quiet:
        say_warning("numba is not installed: the env step runs its numpy reference (the same numbers, slower; "
                    "pip install 'dct[fast]')")


def say_damage(notes) -> None:
    """What damaged or unfinished logs lost, as ONE yellow warning line (nothing when all were whole)."""
    notes = [str(n) for n in notes if n]
    if notes:
        say_warning("; ".join(notes))


IncludePartial = Annotated[
    bool,
    typer.Option(
        "--include-partial",
        help="from a damaged or unfinished log, also count the episodes it holds no end of (left out by default)",
    ),
]


def _os_message(exc: OSError) -> str:
    where = f" {exc.filename}" if exc.filename else ""
    return f"cannot access{where}: {exc.strerror or exc.__class__.__name__}"
def choices(name: str, values: Iterable[str]) -> type[enum.Enum]:
    """A str Enum of `values`: typer then validates the option against them and lists them in --help."""
    return enum.StrEnum(name, {v: v for v in values})


def _metric_names() -> tuple[str, ...]:
    from dct.analysis.names import METRIC_NAMES  # not dct.analysis.metrics: it loads numpy and the recipe

    return METRIC_NAMES


MetricName = choices("name", _metric_names())  # the class name shows in --help: <list[name]>


def _registry_choices() -> tuple[type[enum.Enum], type[enum.Enum]]:
    # the names only: dct.registry itself loads YAML, hashing and sockets that --help does not need
    from dct.core.run_states import DERIVED_STATUSES, RUN_KINDS, RUN_STATUSES

    return choices("RunStatus", (*RUN_STATUSES, *DERIVED_STATUSES)), choices("RunKindName", RUN_KINDS)


RunStatus, RunKindName = _registry_choices()
FigureFormat = choices("FigureFormat", ("png", "pdf", "svg"))


def _stat_names() -> tuple[str, ...]:
    from dct.analysis.names import STATS

    return STATS


StatName = choices("StatName", _stat_names())
Dpi = Annotated[int | None, typer.Option("--dpi", min=10, max=2400, help="raster resolution of PNG figures "
                                          "(default 100; pdf/svg stay vector)")]


def dump_json(data) -> None:
    """Machine-readable output on stdout: indented JSON, NaN/inf as null, numpy values as numbers."""
    import orjson

    typer.echo(orjson.dumps(data, option=orjson.OPT_INDENT_2 | orjson.OPT_SERIALIZE_NUMPY,
                            default=str).decode())


@contextlib.contextmanager
def user_errors():
    """Turn library errors into one red line on stderr and the error's exit code (never a traceback).
    OS errors (a folder that is a file, unwritable, /proc), text that is not UTF-8 and inputs too large
    to hold are the user's input too: exit 2 with what went wrong."""
    try:
        with warnings.catch_warnings():
            # numpy's overflow / invalid-value warnings: a diverging simulation is stopped and said once
            warnings.simplefilter("ignore", RuntimeWarning)
            yield
    except DctError as exc:
        say_error(str(exc))
        raise typer.Exit(exc.exit_code) from None
    except KeyboardInterrupt:
        err_console.print(Text("interrupted", style="yellow"))
        raise typer.Exit(130) from None
    except OSError as exc:
        say_error(_os_message(exc))
        raise typer.Exit(InputError.exit_code) from None
    except UnicodeDecodeError as exc:
        say_error(f"a file is not UTF-8 text (byte {exc.start}: {exc.reason})")
        raise typer.Exit(InputError.exit_code) from None
    except (OverflowError, FloatingPointError) as exc:
        say_error(f"a recipe value is too large to compute with ({type(exc).__name__}); use a smaller one")
        raise typer.Exit(InputError.exit_code) from None
    except MemoryError:
        say_error("out of memory: an input asks for more than this machine holds (lower a count or duration)")
        raise typer.Exit(InputError.exit_code) from None


def runs_dir_default() -> Path:
    """The registry when --runs-dir is not given: the library's default ($DCT_RUNS_DIR, else ./runs)."""
    from dct.registry import default_runs_dir

    return default_runs_dir()


def resolve_source(recipe_file, run_id: str | None, overrides, runs_dir: Path, option: str):
    """Either a recipe file or a run to reuse (its resolved.yaml), never both: (recipe, text, run or None)."""
    from dct.core.errors import RecipeError
    from dct.core.recipe import load_recipe, load_recipe_dict, recipe_from_dict
    from dct.registry import find_run

    if (recipe_file is None) == (run_id is None):
        raise RecipeError(f"give either a RECIPE file or {option} ID")
    if run_id is None:
        return load_recipe(recipe_file, overrides), read_text(recipe_file), None
    run = find_run(runs_dir, run_id)
    resolved = run.dir / "resolved.yaml"
    recipe = recipe_from_dict(load_recipe_dict(resolved, overrides), source=f"run {run.id}")
    return recipe, read_text(resolved), run


def with_fcd(overrides, sumo_fcd) -> list[str] | None:
    """--sumo-fcd PATH is the override sim.sumo.fcd_path=PATH."""
    return overrides if sumo_fcd is None else [*(overrides or []), f"sim.sumo.fcd_path={sumo_fcd}"]


def torch_single_thread() -> None:
    """Torch threads from the free cores (dct.agents.threads): 1 beside a busy core, where intra-op threads
    make each update several times slower (measured)."""
    from dct.agents.threads import set_torch_threads

    set_torch_threads()
