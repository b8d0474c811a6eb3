"""The `dct` command: typer app wiring every command group."""

from __future__ import annotations

import contextlib
import io
import os
import sys

import typer
from typer.core import TyperGroup

from dct.cli import (
    analysis_cmd,
    channel_cmd,
    checkpoints_cmd,
    eval_cmd,
    export_cmd,
    methods_cmd,
    oracle_cmd,
    policies_cmd,
    recipe_cmd,
    regimes_cmd,
    replay_cmd,
    runs_cmd,
    scene_cmd,
    stress_cmd,
    sweep_cmd,
    train_cmd,
    tune_cmd,
    yardsticks_cmd,
)
from dct.cli.help_text import hide_flag_types, unwrap_commands

# click's usage-error base, whether typer vendors click (0.2x) or uses the click package
_CLICK_ERROR = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")


class OneLineErrors(TyperGroup):
    """Usage errors (unknown option, a value outside its choices) as one red line and exit 2, like the
    library's errors, instead of typer's boxed usage panel."""

    def main(self, *args, standalone_mode: bool = True, **kwargs):
        if not standalone_mode:
            return super().main(*args, standalone_mode=False, **kwargs)
        from dct.cli.common import err_console, say_error

        try:
            code = super().main(*args, standalone_mode=False, **kwargs)
        except _CLICK_ERROR as exc:
            message = exc.format_message()
            if message:  # a bare `dct` has already printed its help
                where = getattr(exc, "ctx", None)
                hint = f" (see {where.command_path} --help)" if where is not None else ""
                say_error(f"{message}{hint}")  # as text: a `[x]` in the user's input is not rich markup
            sys.exit(exc.exit_code)
        except typer.Abort:
            err_console.print("[yellow]aborted[/]")
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(
    cls=OneLineErrors,
    name="dct",
    help="MARL platoon control over imperfect V2V radio: train, evaluate and compare controllers; "
    "every step is logged to runs/<id>/log.mcap.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=True,
)
app.add_typer(recipe_cmd.app, name="recipe")
app.command("train")(train_cmd.train_command)
app.command("eval")(eval_cmd.eval_command)
app.command("checkpoints")(checkpoints_cmd.checkpoints_command)
app.command("runs")(runs_cmd.runs_command)
app.command("show")(runs_cmd.show_command)
app.command("channel")(channel_cmd.channel_command)
app.command("sweep")(sweep_cmd.sweep_command)
app.command("report")(sweep_cmd.report_command)
app.command("heatmap")(analysis_cmd.heatmap_command)
app.command("compare")(analysis_cmd.compare_command)
app.command("curves")(analysis_cmd.curves_command)
app.command("tune")(tune_cmd.tune_command)
app.command("oracle")(oracle_cmd.oracle_command)
app.command("methods")(methods_cmd.methods_command)
app.command("yardsticks")(yardsticks_cmd.yardsticks_command)
app.command("replay")(replay_cmd.replay_command)
app.command("export")(export_cmd.export_command)
app.command("scene")(scene_cmd.scene_command)
app.command("stress")(stress_cmd.stress_command)
app.add_typer(policies_cmd.app, name="policies")
app.add_typer(regimes_cmd.app, name="regimes")


@app.command("leaders")
def leaders_command() -> None:
    """List the bundled NGSIM I-80 leader profiles and the synthetic stress leaders."""
    from rich.table import Table

    from dct.cli.common import console
    from dct.core.recipe import LeaderConfig
    from dct.data.leaders import STRESS_LEADERS, bundled_profiles, resolve_profile

    table = Table(title="bundled leader profiles (NGSIM I-80 and stress-*, 0.1 s)")
    for col in ("name", "duration s", "mean m/s", "min m/s", "max m/s"):
        table.add_column(col)
    for name in [*bundled_profiles(), *STRESS_LEADERS]:
        p = resolve_profile(name, LeaderConfig(), 0.1)
        v = p.speed_mps
        table.add_row(name, f"{(p.steps - 1) * p.dt_s:.1f}", f"{v.mean():.2f}", f"{v.min():.2f}", f"{v.max():.2f}")
    console.print(table)


unwrap_commands(app)
hide_flag_types()


def _tolerant_streams() -> None:
    """Output a terminal or pipe cannot encode (`PYTHONIOENCODING=ascii`, a C locale) shows as `?`
    instead of ending the command."""
    for stream in (sys.stdout, sys.stderr):
        if isinstance(stream, io.TextIOWrapper):
            stream.reconfigure(errors="replace")


def _output_lost(exc: OSError) -> int:
    """stdout cannot take the output (a full device, a closed pipe): one line on stderr, exit 2, and
    stdout pointed at /dev/null so the interpreter's last flush does not fail again."""
    from dct.cli.common import say_error

    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    with contextlib.suppress(OSError, ValueError):
        say_error(f"cannot write the output to stdout: {exc.strerror or exc.__class__.__name__}")
    return 2


def main() -> None:
    _tolerant_streams()
    try:
        app()
        code = 0
    except SystemExit as exc:
        code = exc.code
    except OSError as exc:  # a write to stdout outside a command's error boundary (a table printed at its end)
        code = _output_lost(exc)
    try:
        sys.stdout.flush()
    except OSError as exc:
        code = _output_lost(exc)
    sys.exit(code)


def __getattr__(name: str):
    # `cli`: the click group typer builds from `app`, for tools that read click commands (the docs'
    # CLI reference through mkdocs-click); built on first access, so `dct` itself pays nothing for it
    if name == "cli":
        return typer.main.get_command(app)
    raise AttributeError(f"module 'dct.cli.main' has no attribute {name!r}")


if __name__ == "__main__":
    main()
