"""Rich progress bars for long work (training, evaluation)."""

from __future__ import annotations

import contextlib

from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from dct.cli.common import err_console


class _Rate(ProgressColumn):
    """Steps per second (blank until rich has a speed estimate)."""

    def render(self, task) -> Text:
        return Text("" if task.speed is None else f"{task.speed:,.0f} steps/s", style="progress.data.speed")


@contextlib.contextmanager
def step_progress(description: str, total: int, quiet: bool = False, extra: str = ""):
    """Yields advance(n, **fields); renders steps, steps/s and ETA on stderr (nothing when quiet)."""
    if quiet:
        yield lambda n=1, **_: None
        return
    columns = [
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        _Rate(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        TextColumn("{task.fields[info]}"),
    ]
    with Progress(*columns, console=err_console, transient=False, refresh_per_second=4) as bar:
        task = bar.add_task(description, total=total, info=extra)

        def advance(n: int = 1, **fields) -> None:
            info = fields.pop("info", None)
            bar.update(task, advance=n, **({"info": info} if info is not None else {}))

        yield advance
