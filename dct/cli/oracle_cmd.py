"""`dct oracle`: the optimal-control references (preview bound, centralised LQR) on a recipe's or run's episodes."""

from __future__ import annotations

from pathlib import Path

import orjson
import typer
from rich.table import Table

from dct.cli.common import Overrides, RunsDir, console, resolve_source, runs_dir_default, user_errors


def oracle_command(
    recipe_file: Path | None = typer.Argument(None, help="the recipe whose eval episodes the references run on"),
    run: str | None = typer.Option(
        None, "--run", help="compute the references on the episodes this run was judged on (its resolved recipe); "
        "the table then shows the run beside them with its gap to the bound",
    ),
    only: str | None = typer.Option(None, "--only", help="one reference only: oracle-preview or oracle-lqr"),
    overrides: Overrides = None,
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar and no table"),
    runs_dir: RunsDir = None,
) -> None:
    """Compute the two optimal-control references on the same episodes and record each as an eval run.

    oracle-preview knows the leader's whole trajectory in advance and solves one centralised QP per
    episode: a lower bound on the all-CAV mean S_i that no causal controller can beat. oracle-lqr is the
    causal centralised LQR with perfect information: what perfect communication is worth. Both ignore the
    channel. The runs are tagged `oracle_for` the recipe or run, and `compare` and `report` read them
    like any method. A QP that fails names its episode and no bound is recorded.
    """
    from dct.analysis.bound import TEST, TRAIN, gap_to_bound, mean_s
    from dct.cli.progress import step_progress
    from dct.core.errors import RecipeError
    from dct.loops.evaluate import total_eval_steps
    from dct.loops.oracle import oracle_recipe, run_oracles
    from dct.loops.validate import check_recipe
    from dct.methods import BOUND, ORACLES, label
    from dct.registry import ensure_root

    runs_dir = runs_dir or runs_dir_default()
    with user_errors():
        if only is not None and only not in ORACLES:
            raise RecipeError(f"--only: {only!r} is not an oracle ({', '.join(ORACLES)})")
        which = (only,) if only else ORACLES
        recipe, _, source = resolve_source(recipe_file, run, overrides, runs_dir, "--run")
        for name in which:
            check_recipe(oracle_recipe(recipe, name))
        ensure_root(runs_dir)
        total, runs = total_eval_steps(recipe), []
        for name in which:
            with step_progress(f"{name} {recipe.name}", total, quiet) as advance:
                runs += run_oracles(recipe, runs_dir, reference_of=source.id if source else recipe.name,
                                    which=(name,), progress=lambda _name, adv=advance: adv)  # fmt: skip
    by_name = {name: orjson.loads((r.dir / "metrics.json").read_bytes()) for name, r in zip(which, runs, strict=True)}
    rows = [(label(name), metrics, r.id) for (name, metrics), r in zip(by_name.items(), runs, strict=True)]
    if source is not None and (source.dir / "metrics.json").exists():
        rows.insert(0, (source.id, orjson.loads((source.dir / "metrics.json").read_bytes()), source.id))
    bound = {split: mean_s(by_name[BOUND], split) if BOUND in by_name else None for split in (TRAIN, TEST)}
    if not quiet:
        table = Table(title=f"references on the episodes of {source.id if source else recipe.name}")
        table.add_column("method")
        for split in (TRAIN, TEST):
            table.add_column(f"S_i all CAVs, {split}", justify="right")
            table.add_column(f"gap to bound, {split}", justify="right")
        for name, metrics, _ in rows:
            cells = []
            for split in (TRAIN, TEST):
                s = mean_s(metrics, split)
                gap = gap_to_bound(s, bound[split])
                cells += ["—" if s is None else f"{s:.4f}", "—" if gap is None else f"{100 * gap:+.1f} %"]
            table.add_row(name, *cells)
        console.print(table)
    for name, r in zip(which, runs, strict=True):
        console.print(f"{name} run [bold]{r.id}[/] -> {r.dir}")
