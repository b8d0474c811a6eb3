"""`dct runs` and `dct show`: the experiment registry as a table, and one run in detail."""

from __future__ import annotations

import json

import typer
from rich.table import Table
from rich.text import Text

from dct.cli.common import (
    RunKindName,
    RunsDir,
    RunStatus,
    console,
    dump_json,
    runs_dir_default,
    say_error,
    say_warning,
    user_errors,
)

STATUS_COLUMNS = ("id", "kind", "status", "method")
OPTIONAL_COLUMNS = ("created", "recipe", "parent")  # shown in this order while the terminal is wide enough
STATUS_STYLE = {"done": "green", "running": "cyan", "failed": "red", "interrupted": "yellow", "stale": "magenta",
                "corrupt": "bold red", "damaged": "red"}


def _known_method(name: str) -> None:
    """A --method that no registry method or installed plugin has is a typo: say so (a module:Class path
    or an import path is taken as given, its code may be gone)."""
    from dct.controllers.plugin import plugin_entry_points
    from dct.core.errors import RecipeError
    from dct.methods import METHODS

    if name not in METHODS and name not in plugin_entry_points():
        raise RecipeError(f"--method: no method named {name!r} ({', '.join(METHODS)}, a plugin's entry-point name "
                          "or module:Class)")


def runs_command(
    status: RunStatus | None = typer.Option(
        None, help="only runs with this status (stale: 'running' but its process is gone)"
    ),
    kind: RunKindName | None = typer.Option(None, help="only train or eval runs"),
    recipe: str | None = typer.Option(None, help="only runs of this recipe name"),
    method: str | None = typer.Option(
        None, help="only runs of this method: its algo.name (a registry method, a plugin's entry-point name or "
        "module:Class) or the import path run.json records"
    ),
    as_json: bool = typer.Option(False, "--json", help="machine-readable output"),
    runs_dir: RunsDir = None,
) -> None:
    """List runs, newest first."""
    from dct.registry import list_runs

    with user_errors():
        if method is not None and ":" not in method:
            _known_method(method)
        rows = list_runs(runs_dir or runs_dir_default(), status=status and status.value, kind=kind and kind.value,
                         recipe=recipe, method=method)
    if as_json:
        typer.echo(json.dumps(rows, indent=2, default=str))
        return
    console.print(runs_table(rows, console.width))
    for state in ("corrupt", "damaged"):
        bad = [r for r in rows if r.get("status") == state]
        if bad:
            say_warning(f"{len(bad)} run(s) {state}: " + "; ".join(f"{r['id']}: {r.get('error')}" for r in bad))


def runs_table(rows: list[dict], width: int) -> Table:
    """The listing: id, kind, status and method (its label and salient settings) always; then created,
    recipe and parent, each while the table still fits `width` (ids stay whole and copyable)."""
    if rows:  # the registry's labels (pydantic) only when there is a row to label
        from dct.analysis.run_names import method_title

    def cells(r: dict) -> dict[str, Text]:
        st = r.get("status", "?")
        # Text cells: whatever run.json holds is shown as written, never read as rich markup
        return {"id": Text(r["id"]), "kind": Text(str(r.get("kind", ""))),
                "status": Text(st, style=STATUS_STYLE.get(st, "white")),
                "method": Text("" if st == "corrupt" else method_title(r.get("method"), r.get("settings"))),
                "created": Text(str(r.get("created", ""))[:16].replace("T", " ")),
                "recipe": Text(str(r.get("recipe") or "")), "parent": Text(str(r.get("parent") or "")[-6:])}

    table_rows = [cells(r) for r in rows]
    widths = {c: max([len(c)] + [len(row[c].plain) for row in table_rows]) for c in STATUS_COLUMNS + OPTIONAL_COLUMNS}
    shown = list(STATUS_COLUMNS)
    for col in OPTIONAL_COLUMNS:
        if sum(widths[c] + 3 for c in [*shown, col]) + 1 <= width:
            shown.append(col)
    table = Table(title=f"{len(rows)} run(s)")
    for col in shown:
        # the method wraps at its commas where the terminal is narrow; ids, times and names stay whole
        table.add_column(col, no_wrap=col != "method", min_width=min(widths[col], 14) if col == "method" else None)
    for row in table_rows:
        table.add_row(*(row[c] for c in shown))
    return table


def show_command(
    run_id: str = typer.Argument(..., help="run id or unique prefix"),
    as_json: bool = typer.Option(False, "--json", help="machine-readable output: run.json, files, metrics.json"),
    runs_dir: RunsDir = None,
) -> None:
    """One run: its record, files and metrics."""
    from dct.cli.tables import metrics_table, read_metrics
    from dct.registry import find_run

    with user_errors():
        run = find_run(runs_dir or runs_dir_default(), run_id)
        info = run.info
        files = sorted(p.relative_to(run.dir).as_posix() for p in run.dir.rglob("*")
                       if p.is_file() and not p.name.startswith("."))
        metrics = read_metrics(run, required=False)
    if as_json:
        dump_json({"run": {**info, "status": run.status}, "dir": str(run.dir), "files": files, "metrics": metrics})
        return
    table = Table(show_header=False, title=run.id)
    for key in ("kind", "status", "parent", "recipe", "method", "code", "seed", "created", "started", "ended", "heartbeat",
                "checkpoint", "error", "git"):
        if key in info:
            value = run.status if key == "status" else info[key]
            table.add_row(key, Text(json.dumps(value, default=str) if isinstance(value, dict) else str(value)))
    table.add_row("files", Text("\n".join(files)))
    console.print(table)
    if metrics:
        damage = metrics.get("log_damage")
        if damage:
            say_warning(f"run {run.id}: metrics.json was computed from a damaged log: {damage.get('bytes_unread', '?')} "
                        f"bytes unreadable, {damage.get('fragments', '?')} unfinished episode(s) "
                        f"{'counted' if damage.get('fragments_included') else 'left out'}")
        try:
            console.print(metrics_table(run, metrics))
        except (KeyError, TypeError, ValueError, AttributeError, IndexError):
            say_error(f"run {run.id}: metrics.json does not hold the metrics dct writes")
            raise typer.Exit(2) from None
