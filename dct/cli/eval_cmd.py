"""`dct eval`: evaluate a classical controller from a recipe, a trained run's checkpoint, or a shipped policy."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from dct.cli.common import (
    Overrides,
    RunsDir,
    check_kernel,
    console,
    resolve_source,
    runs_dir_default,
    say_damage,
    torch_single_thread,
    user_errors,
    with_fcd,
)


def eval_command(
    recipe_file: Path | None = typer.Argument(
        None, help="recipe of a non-learning controller (classical, yardstick or oracle: `dct methods` lists them), "
        "or of a plugin (algo.name module:Class or a dct.methods entry point); with --policy, the recipe (eval set) "
        "to run it on"
    ),
    run: str | None = typer.Option(None, "--run", help="evaluate this run (id or unique prefix)"),
    checkpoint: str | None = typer.Option(
        None, "--checkpoint", help="with --run: which checkpoint(s). STEP: that one (default: the last; a damaged "
        "last one is refused, name another). `all`, or a range FIRST:LAST of env steps (both ends included, either "
        "optional: 100000: is every checkpoint from 100k on; 100k works too): one eval run per checkpoint on the "
        "recipe's eval set with the test split always added (--set eval.splits=[] or eval.profiles=... does not drop "
        "it, unlike in a plain eval), and one on the stress leaders; then `dct checkpoints ID` shows the curve",
    ),
    stress: bool = typer.Option(
        True, "--stress/--no-stress", help="with a set of checkpoints: also evaluate each on the stress leaders"
    ),
    policy: str | None = typer.Option(
        None, "--policy", help="evaluate this shipped policy (`dct policies`, or a policy folder) on its own "
        "recipe, or on RECIPE; the recipe must fit its networks (method, vehicles, features). A learning method's "
        "name evaluates its recommended family (marked in `dct policies`): every seed, one eval run each",
    ),
    overrides: Overrides = None,
    sumo_fcd: Path | None = typer.Option(
        None, "--sumo-fcd", help="with sim.backend sumo: also write SUMO's floating-car data (FCD) to this file"
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar and no table"),
    yardstick: bool = typer.Option(
        True, "--yardstick/--no-yardstick", envvar="DCT_YARDSTICK", help="under the tables, tuned PATH CACC "
        "and lqr-cacc on the same episodes (registry runs: computed once, then reused); DCT_YARDSTICK=0 makes "
        "--no-yardstick the default",
    ),
    runs_dir: RunsDir = None,
) -> None:
    r"""Evaluate every eval profile x seed of a recipe; every step goes to a new eval run's log.mcap.

    With --run, the run's resolved recipe is reused (with --set overrides, e.g.
    --set 'eval.profiles=\[my_leader.csv]'), and a trained run's policy is taken from its checkpoint.
    With --policy NAME, a shipped policy is evaluated the same way, without training; with --policy
    METHOD (e.g. the proposed method's name), every seed of that method's recommended policy family, one
    eval run each, and a table of the seeds' headlines.

    The tables come one per split: the train profiles, the test split, and "custom: FILE" for leaders of
    your own. An --set eval.profiles=... without an --set eval.splits=... evaluates those profiles alone
    (eval.splits=[]): a recipe's test split is added only when asked for. Under each table, tuned PATH CACC
    and lqr-cacc run on the same episodes (--no-yardstick skips them; the gap to the preview bound shows
    once `dct yardsticks` or `dct oracle` has computed the bound there).

    With --checkpoint all (or FIRST:LAST) every (selected) checkpoint is evaluated, each as its own eval
    run, and --set applies to every one (e.g. --set sim.backend=numpy: bit-exact with SUMO, and cheaper).
    Those evals always include the test split, whatever eval.splits or eval.profiles say, so that every
    point of the curve in `dct checkpoints` has its test-split S_i.
    """
    from dct.analysis.loaders import run_label
    from dct.cli.checkpoints_cmd import eval_checkpoint_set
    from dct.cli.progress import step_progress
    from dct.cli.tables import eval_headline_table, read_metrics, split_tables
    from dct.loops.checkpoint_evals import parse_checkpoints
    from dct.loops.evaluate import evaluate, total_eval_steps
    from dct.loops.validate import check_recipe
    from dct.registry import ensure_root

    runs_dir = runs_dir or runs_dir_default()
    with user_errors():
        selection = parse_checkpoints(checkpoint) if checkpoint is not None else None
    if selection is not None and not selection.single and policy is None:
        return eval_checkpoint_set(run, selection, overrides, stress, quiet, runs_dir, sumo_fcd)
    overrides = own_eval_set(overrides)
    if policy is not None:
        with user_errors():
            sources = shipped_sources(policy, recipe_file, run, checkpoint, with_fcd(overrides, sumo_fcd))
        if len(sources) > 1:
            return _eval_family(policy, sources, quiet, runs_dir)
    with user_errors():
        if policy is not None:
            (recipe, text, controller, tags), parent = sources[0], None
        else:
            recipe, text, source = resolve_source(recipe_file, run, with_fcd(overrides, sumo_fcd), runs_dir, "--run")
            parent, tags = (source.id if source else None), None
            check_recipe(recipe)
            controller = build_controller(recipe, runs_dir, parent, selection and selection.first)
        check_kernel(recipe, quiet)
        ensure_root(runs_dir)
        say_damage(getattr(controller, "source_damage", []))
        with step_progress(f"eval {recipe.name}", total_eval_steps(recipe), quiet) as advance:
            result = evaluate(recipe, runs_dir, controller, recipe_text=text, parent=parent, progress=advance,
                              tags=tags)
    if not quiet:
        with user_errors():
            metrics = read_metrics(result)
            yardsticks, bound = eval_yardstick_rows(recipe, runs_dir) if yardstick else ([], None)
        label, files = run_label(result), custom_files(recipe)
        for table in split_tables(result, metrics, label, yardsticks, files):
            console.print(table)
        console.print(eval_headline_table(metrics, label, yardsticks, bound, files))
    used = f" with checkpoint {result.info['checkpoint']}" if result.info.get("checkpoint") is not None else ""
    used += f" of policy {escape(tags['policy'])}" if tags else ""
    console.print(f"eval run [bold]{result.id}[/]{used} -> {result.dir}")


def own_eval_set(overrides: list[str] | None) -> list[str] | None:
    """An --set eval.profiles=... names the eval set: without an --set eval.splits=... too, the recipe's
    splits are dropped (eval.splits=[]), so leaders of one's own never bring the test split along."""
    keys = [o.partition("=")[0].strip() for o in overrides or []]
    if "eval.profiles" in keys and "eval.splits" not in keys and "eval" not in keys:
        return [*overrides, "eval.splits=[]"]
    return overrides


def custom_files(recipe) -> list[str]:
    """The file names (or names) of the eval leaders that belong to no bundled split, in eval order."""
    from dct.data.splits import CUSTOM, eval_refs, split_of

    return [Path(r).name for r in eval_refs(recipe.eval.profiles, recipe.eval.splits) if split_of(r) == CUSTOM]


def eval_yardstick_rows(recipe, runs_dir: Path) -> tuple[list[tuple[str, dict]], dict | None]:
    """(row label, metrics.json) of the methods beside a result (dct.loops.yardsticks.beside_result: tuned
    PATH CACC, lqr-cacc) on the recipe's episodes, each reused from the registry where it ran before (a bar
    while one is computed); a tuned method without gains tuned in the recipe's setting is a row that says so
    (metrics {}). Then the preview bound's metrics.json where it has been computed there (else None)."""
    from dct.cli.progress import step_progress
    from dct.cli.tables import read_metrics
    from dct.loops.evaluate import total_eval_steps
    from dct.loops.yardsticks import (
        NO_TUNED,
        beside_result,
        cache_key,
        cached_bound,
        cached_runs,
        evaluate_contenders,
    )
    from dct.methods import label
    from dct.report.yardsticks import row_name

    items, cache, total = beside_result(recipe), cached_runs(runs_dir), total_eval_steps(recipe)
    rows = []
    for b in items:
        c = b.contender
        if c is None:
            rows.append((f"{label(b.method)}: {NO_TUNED}", {}))
            continue
        with step_progress(f"yardstick {row_name(c)}", total, cache_key(c) in cache) as advance:
            ((_, _, metrics),) = evaluate_contenders([c], runs_dir, progress=lambda _c, adv=advance: adv)
        rows.append((row_name(c), metrics))
    bound = cached_bound(recipe, cached_runs(runs_dir))
    return rows, (read_metrics(bound) if bound is not None else None)


def build_controller(recipe, runs_dir, parent_id, checkpoint):
    """A classical controller, or the trained policy of `parent_id` for learning recipes."""
    from dct.controllers.factory import build_controller as build
    from dct.registry import find_run

    if recipe.is_learning and parent_id is not None:
        torch_single_thread()
    source = find_run(runs_dir, parent_id) if recipe.is_learning and parent_id is not None else None
    return build(recipe, source, checkpoint)


def shipped_sources(name, recipe_file, run, checkpoint, overrides):
    """[(recipe, text, controller, tags)] of `dct eval --policy NAME|METHOD [RECIPE]`, one per policy (a
    method's recommended family: every seed), all checked before anything is written."""
    from dct.core.errors import RecipeError
    from dct.loops.validate import check_recipe
    from dct.policies.catalog import resolve_policies
    from dct.policies.load import load_shipped_controller, policy_recipe

    if run is not None or checkpoint is not None:
        raise RecipeError("--policy evaluates a shipped policy: it takes no --run or --checkpoint")
    out = []
    for policy in resolve_policies(name):
        recipe, text = policy_recipe(policy, recipe_file, overrides)
        check_recipe(recipe)
        torch_single_thread()
        tags = {"policy": policy.name, "source_run": policy.meta.get("source_run")}
        out.append((recipe, text, load_shipped_controller(policy, recipe), tags))
    return out


def _eval_family(name, sources, quiet, runs_dir) -> None:
    """`dct eval --policy METHOD`: one eval run per seed of the recommended family, then the seeds' headlines."""
    from rich.table import Table

    from dct.analysis.bound import TEST, TRAIN, mean_s
    from dct.cli.progress import step_progress
    from dct.cli.tables import read_metrics
    from dct.loops.evaluate import evaluate, total_eval_steps
    from dct.registry import ensure_root

    rows = []
    with user_errors():
        ensure_root(runs_dir)
        for recipe, text, controller, tags in sources:
            with step_progress(f"eval {tags['policy']}", total_eval_steps(recipe), quiet) as advance:
                result = evaluate(recipe, runs_dir, controller, recipe_text=text, progress=advance, tags=tags)
            console.print(f"eval run [bold]{result.id}[/] of policy {escape(tags['policy'])} -> {result.dir}")
            metrics = read_metrics(result)
            rows.append((tags["policy"], mean_s(metrics, TRAIN), mean_s(metrics, TEST)))
    if quiet:
        return
    table = Table(title=f"{name}: its recommended policy, {len(rows)} seeds (mean S_i over all CAVs)")
    for col in ("policy", "train", "test"):
        table.add_column(col, justify="left" if col == "policy" else "right")
    fmt = lambda x: "—" if x is None else f"{x:.4f}"  # noqa: E731
    for policy, train, test in rows:
        table.add_row(escape(policy), fmt(train), fmt(test))
    mean = lambda xs: None if any(x is None for x in xs) else sum(xs) / len(xs)  # noqa: E731
    table.add_row("mean over seeds", fmt(mean([r[1] for r in rows])), fmt(mean([r[2] for r in rows])))
    console.print(table)
    console.print(f"[dim]seed-level intervals beside the yardsticks: dct yardsticks RECIPE --policy {escape(name)}[/dim]")
