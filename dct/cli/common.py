"""What every CLI command shares: consoles, the error boundary, and the common options."""

from __future__ import annotations

import contextlib
import os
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
    typer.Option("--set", help="override a recipe field, e.g. --set channel.model=cv2x (repeatable)"),
]
DEFAULT_RUNS_DIR = Path("runs")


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
    return Path(os.environ.get("DCT_RUNS_DIR", DEFAULT_RUNS_DIR))
