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
    table = Table(title=f"{len(rows)} run(s)")
    wide = console.width >= 110  # ids stay whole and copyable; narrow terminals get fewer columns
    table.add_column("id", no_wrap=True)
    for col in ("kind", "status", "method", *(("recipe", "parent", "created") if wide else ())):
        table.add_column(col, no_wrap=col != "method")
    if rows:  # the registry's labels (pydantic) only when there is a row to label
        from dct.analysis.run_names import method_title
    for r in rows:
        st = r.get("status", "?")
        # Text cells: whatever run.json holds is shown as written, never read as rich markup
        cells = [Text(r["id"]), Text(str(r.get("kind", ""))), Text(st, style=STATUS_STYLE.get(st, "white")),
                 Text("" if st == "corrupt" else method_title(r.get("method"), r.get("settings")))]
        if wide:
            cells += [Text(str(r.get("recipe") or "")), Text(str(r.get("parent") or "")[-6:]),
                      Text(str(r.get("created", ""))[:16].replace("T", " "))]
        table.add_row(*cells)
    console.print(table)
    for state in ("corrupt", "damaged"):
        bad = [r for r in rows if r.get("status") == state]
        if bad:
            say_warning(f"{len(bad)} run(s) {state}: " + "; ".join(f"{r['id']}: {r.get('error')}" for r in bad))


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
