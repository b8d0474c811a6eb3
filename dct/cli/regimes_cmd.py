"""`dct regimes weigh`: the radio weight of regime recipes (recipes/regimes/), and their results page."""

from __future__ import annotations

import shlex
from pathlib import Path

import typer
from rich.table import Table

from dct.cli.common import Overrides, console, user_errors

app = typer.Typer(help="The regime suite: where the radio matters.", no_args_is_help=True)


@app.command("weigh")
def weigh(
    files: list[Path] = typer.Argument(..., help="regime recipe files (a classical controller each)"),
    profiles: str | None = typer.Option(
        None, "--profiles", help="comma-separated profile names instead of the test split (a quick check)"
    ),
    json_out: Path | None = typer.Option(None, "--json", help="also write every weight here as JSON"),
    page: Path | None = typer.Option(None, "--page", help="also write the results page (Markdown) here"),
    record: bool = typer.Option(
        False, "--record", help="also write each measured weight into its recipe's header (the `# Radio weight:` line)"
    ),
    overrides: Overrides = None,
) -> None:
    """S_i(recipe's controller, recipe's channel) / S_i(same, perfect channel) on the test split, same episodes.

    S is the all-CAV mean string stability; the perfect side is channel.model ideal without impairment.
    Nothing is registered: the weight is recomputed from the recipe alone.
    """
    from dct.core.errors import RecipeError
    from dct.core.recipe import load_recipe
    from dct.core.textfile import read_text
    from dct.loops.radio_weight import (
        radio_weight,
        recipe_header,
        record_weight,
        weights_json,
        weights_page,
    )

    subset = [p.strip() for p in profiles.split(",") if p.strip()] if profiles else None
    rows = []
    with user_errors():
        if (page is not None or record) and (subset or overrides):
            raise RecipeError("--page and --record keep the recipes' own test-split weights: leave out --profiles "
                              "and --set")
        recipes = [(f, load_recipe(f, overrides)) for f in files]  # every file validated before anything runs
        for f, recipe in recipes:
            w = radio_weight(recipe, subset)
            text = read_text(f, "recipe", error=RecipeError)
            rows.append((regime_name(f), recipe_header(text), w))
            if record:
                f.write_text(record_weight(text, w))
            console.print(f"{f.stem}: weight {w.weight:.3f} (S {w.regime.mean_s:.4f} / {w.perfect.mean_s:.4f})",
                          highlight=False)  # fmt: skip
    table = Table(title="radio weight: S(regime channel) / S(perfect channel), all-CAV mean S_i")
    for col in ("regime", "weight", "S regime", "S perfect", "collisions", "episodes"):
        table.add_column(col, justify="left" if col == "regime" else "right")
    for name, _, w in rows:
        table.add_row(name, f"{w.weight:.3f}", f"{w.regime.mean_s:.4f}", f"{w.perfect.mean_s:.4f}",
                      f"{w.regime.collisions} / {w.perfect.collisions}", str(w.regime.episodes))  # fmt: skip
    console.print(table)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(weights_json({name: w for name, _, w in rows}))
    if page is not None:
        command = " ".join(["dct", "regimes", "weigh", *_file_words(files), "--page",
                            shlex.quote(str(page))] + (["--json", shlex.quote(str(json_out))] if json_out else [])
                           + (["--record"] if record else []))  # fmt: skip
        page.parent.mkdir(parents=True, exist_ok=True)
        page.write_text(weights_page(rows, command))


def regime_name(path: Path) -> str:
    """A regime's name in tables: its file stem, `tuned/<stem>` for a retuned copy in a tuned/ folder."""
    return f"tuned/{path.stem}" if path.parent.name == "tuned" else path.stem


def _file_words(files: list[Path]) -> list[str]:
    """The files as a user types them: `<dir>/*.yaml` for every recipe of a folder, in the order given."""
    words: list[str] = []
    for folder in dict.fromkeys(f.parent for f in files):
        mine = [f for f in files if f.parent == folder]
        if sorted(folder.glob("*.yaml")) == sorted(mine):
            words.append(shlex.quote(str(folder)) + "/*.yaml")
        else:
            words += [shlex.quote(str(f)) for f in mine]
    return words
