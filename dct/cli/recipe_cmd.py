"""`dct recipe check|schema`: validate a recipe and print it resolved, or print its JSON Schema."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from dct.cli.common import Overrides, console, user_errors

app = typer.Typer(help="Validate recipes and show their schema.", no_args_is_help=True)


@app.command("check")
def check(
    files: list[Path] = typer.Argument(..., help="recipe YAML file(s)"),
    overrides: Overrides = None,
) -> None:
    """Validate FILE (with --set overrides) and print the resolved recipe, every default spelled out; with
    several files, validate each (stopping at the first bad one) and print one ok line per file. A sweep
    file (recipes/sweeps/*.yaml) is checked as `dct sweep` checks it: every cell's training and evaluation
    recipe, with the --set overrides applied to each."""
    from rich.syntax import Syntax

    from dct.core.recipe import load_recipe, recipe_to_yaml
    from dct.loops.validate import check_recipe, check_training
    from dct.sweep.spec import is_sweep_file

    for file in files:
        if is_sweep_file(file):
            _check_sweep(file, overrides)
            continue
        with user_errors():
            recipe = load_recipe(file, overrides)
            notes = check_recipe(recipe)
            if recipe.is_learning:  # a recipe `dct train` takes: its training mix fits its episodes too
                check_training(recipe)
        if len(files) == 1:
            console.print(Syntax(recipe_to_yaml(recipe), "yaml", theme="ansi_dark", background_color="default"))
        for note in notes:
            console.print(f"[dim]{note}[/]")
        console.print(f"[green]ok[/] {file}")


def _check_sweep(file: Path, overrides: list[str] | None) -> None:
    from dct.sweep.cells import expand_cells, validate_cells
    from dct.sweep.spec import load_sweep_file

    with user_errors():
        spec, base, _ = load_sweep_file(file, overrides)
        with console.status(f"checking the cells of sweep {spec.name}"):
            learning = validate_cells(spec, base)
    cells, trainings = len(expand_cells(spec)), sum(learning.values())
    console.print(f"[green]ok[/] {file} (sweep {spec.name}: {cells} cell(s), {trainings} training(s))")


@app.command("schema")
def schema() -> None:
    """Print the JSON Schema of a recipe (for editors and tooling)."""
    from dct.core.recipe import recipe_schema

    typer.echo(json.dumps(recipe_schema(), indent=2))
