"""`dct yardsticks`: contenders beside lqr-cacc, dmpc-cacc and the optimal-control bound, on the same episodes."""

from __future__ import annotations

import shlex
from pathlib import Path

import typer
from rich.table import Table

from dct.cli.common import Overrides, RunsDir, console, runs_dir_default, user_errors


def yardsticks_command(
    recipe_file: Path = typer.Argument(..., help="the recipe whose eval episodes everything runs on (profiles, "
                                       "splits, seeds, channel, platoon, simulator)"),
    with_recipes: list[Path] = typer.Option([], "--with", help="a classical controller's recipe (its algo section "
                                            "and radar setting run on the base episodes); repeatable"),
    policies: list[str] = typer.Option([], "--policy", help="a shipped policy (`dct policies`) run on the base "
                                       "episodes; policies differing only in -sN are one row with seed-level CIs; a "
                                       "learning method's name (dct-marl) runs its recommended family, every seed"),
    out: Path | None = typer.Option(None, "--out", help="write README.md, records.json and gap_to_bound.png here"),
    overrides: Overrides = None,
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bars and no table"),
    runs_dir: RunsDir = None,
) -> None:
    """Evaluate every contender and the yardsticks on the same episodes and tabulate the gap to the bound.

    The yardsticks always join: lqr-cacc and dmpc-cacc at their default weights, oracle-lqr (centralised,
    perfect information) and oracle-preview (the perfect-preview optimum, a lower bound). The headline is
    the mean S_i over all CAVs; CAV2-5 is a secondary column. Every evaluation is a registry run, reused
    by later calls on the same episodes.
    """
    from dct.cli.progress import step_progress
    from dct.core.errors import RecipeError
    from dct.core.recipe import load_recipe
    from dct.loops.evaluate import total_eval_steps
    from dct.loops.validate import check_recipe
    from dct.loops.yardsticks import cache_key, cached_runs, contenders, evaluate_contenders
    from dct.registry import ensure_root, write_bytes_atomic, write_text_atomic
    from dct.report.yardsticks import render_figure, render_markdown, yardstick_records

    runs_dir = runs_dir or runs_dir_default()
    with user_errors():
        base = load_recipe(recipe_file, overrides)
        if out is not None and out.exists() and not out.is_dir():
            raise RecipeError(f"--out {out}: not a folder")
        items = contenders(base, list(with_recipes), list(policies))
        for c in items:
            check_recipe(c.recipe)
        ensure_root(runs_dir)
        total, cache = total_eval_steps(base), cached_runs(runs_dir)
        evaluated = []
        for c in items:
            cached = cache_key(c) in cache  # a reused run needs no bar
            with step_progress(f"{c.recipe.algo.name} {c.source}", total, quiet or cached) as advance:
                evaluated += evaluate_contenders([c], runs_dir, progress=lambda _c, adv=advance: adv)
        records = yardstick_records(evaluated)
    if not quiet:
        table = Table(title=f"on the episodes of {base.name}: all-CAV mean S_i (headline), gap to the preview bound")
        for col in ("method", "information", "seeds", "train", "test", "gap, test", "CAV2–5 test (secondary)"):
            table.add_column(col, justify="left" if col in ("method", "information") else "right")
        for r in records:
            tr, te = r.splits.get("train"), r.splits.get("test")
            gap = "—" if not te or te.gap_to_bound is None else f"{100 * te.gap_to_bound:+.1f} %"
            table.add_row(r.row, r.information, str(r.seeds), f"{tr.s_all:.4f}" if tr else "—",
                          f"{te.s_all:.4f}" if te else "—", gap, f"{te.s_cav2_5:.4f}" if te else "—")  # fmt: skip
        console.print(table)
    if out is not None:
        import dataclasses

        import orjson

        args = [str(recipe_file)] + [a for p in with_recipes for a in ("--with", str(p))]
        args += [a for p in policies for a in ("--policy", p)] + [a for o in overrides or [] for a in ("--set", o)]
        command = "dct yardsticks " + shlex.join([*args, "--out", str(out)])
        note = (f"Episodes: the eval set of `{recipe_file}` ({base.eval.seeds and len(base.eval.seeds)} eval seed(s); "
                f"channel `{base.channel.model}`; simulator `{base.sim.backend}`). Every method runs on exactly these "
                "episodes.")  # fmt: skip
        with user_errors():
            out.mkdir(parents=True, exist_ok=True)
            write_text_atomic(out / "README.md", render_markdown(records, title=f"Yardsticks on {base.name}",
                                                                  command=command, episodes_note=note))  # fmt: skip
            write_bytes_atomic(out / "records.json", orjson.dumps([dataclasses.asdict(r) for r in records],
                                                                  option=orjson.OPT_INDENT_2))  # fmt: skip
            render_figure(records, out / "gap_to_bound.png")
        console.print(f"wrote {out / 'README.md'}")
