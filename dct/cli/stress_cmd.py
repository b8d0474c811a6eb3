"""`dct stress`: judge a controller (recipe or trained run) on the stress suite, safety layer on and off."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from dct.analysis.names import BLACKOUT_CASE_NAMES, EPISODE_SET_NAMES
from dct.cli.common import Overrides, RunsDir, choices, console, resolve_source, runs_dir_default, user_errors
from dct.core.errors import RecipeError
from dct.loops.stress import STRESS_CONDITIONS

SAFETY_CHOICES = {"both": (True, False), "on": (True,), "off": (False,)}
StressCondition = choices("StressCondition", STRESS_CONDITIONS)
SafetySwitch = choices("SafetySwitch", SAFETY_CHOICES)
BlackoutCase = choices("BlackoutCase", BLACKOUT_CASE_NAMES)
EpisodeSet = choices("EpisodeSet", EPISODE_SET_NAMES)
REFERENCE_RECIPE = Path("recipes/paper/tuned/acc.yaml")


def _ratio_cell(x: float | None, ratio: float | None, spec: str) -> str:
    return _cell(x, spec) + ("" if ratio is None else f" ({ratio:.2f}×)")


def blackout_table(rows: list[dict]) -> Table:
    """One line per (episode set, case, method), each figure beside its ratio to the reference (the first method)."""
    table = Table(title="dct stress --blackout (ratios: × the reference on the same episodes)")
    for col in ("episodes", "case", "method", "sensors", "S_i", "worst RMS jerk", "min gap m", "collisions", "re-converge s"):
        table.add_column(col, justify="left" if col in ("episodes", "case", "method", "sensors") else "right",
                         no_wrap=col != "sensors")
    for r in rows:
        q = r["ratio"]
        rec = "—" if "reconverge_s" not in r else (
            f"never ({r['not_reconverged']} ep.)" if r["reconverge_s"] is None else f"{r['reconverge_s']:.1f}")
        table.add_row(
            f"{r['episodes_set']} ({r['episodes']})", r["case"], r["method"], r.get("sensors", ""), _s_i_cell(r),
            _ratio_cell(r["worst_rms_jerk_mps3"], q.get("worst_rms_jerk_mps3"), ".3f"),
            _ratio_cell(r["min_gap_m"], q.get("min_gap_m"), ".2f"), str(r["collisions"]), rec,
            style="red" if r["collisions"] else "",
        )
    return table


def _s_i_cell(row: dict) -> str:
    """S_i, its seed-level interval where the row is a mean over seeds, and its ratio to the reference."""
    interval = f" [{row['s_i_lo']:.4f}, {row['s_i_hi']:.4f}]" if row.get("s_i_lo") is not None else ""
    q = row["ratio"].get("s_i")
    return _cell(row["s_i"], ".4f") + interval + ("" if q is None else f" ({q:.2f}×)")


def _cell(x: float | None, spec: str) -> str:
    return "—" if x is None else f"{x:{spec}}"


def stress_table(rows: list[dict]) -> Table:
    """One line per (condition, safety): collisions (collided episodes), worst min gap / TTC, share of steps cut."""
    methods = sorted({r["method"] for r in rows})
    table = Table(title=f"dct stress: {', '.join(methods)}")
    for col in ("condition", "safety", "episodes", "collisions", "min gap m", "min TTC s", "cut %"):
        table.add_column(col, justify="left" if col in ("condition", "safety") else "right", no_wrap=True)
    for r in rows:
        table.add_row(
            r["condition"] if len(methods) == 1 else f"{r['method']} {r['condition']}",
            "on" if r["safety"] else "off", str(r["episodes"]), f"{r['collisions']} ({r['collided_episodes']})",
            _cell(r["min_gap_m"], ".2f"), _cell(r["min_ttc_s"], ".2f"), _cell(r["intervention_pct"], ".2f"),
            style="red" if r["collisions"] else "",
        )
    return table


def stress_command(
    recipe_file: Path | None = typer.Argument(None, help="recipe of a classical controller"),
    run: str | None = typer.Option(None, "--run", help="a trained run (id or unique prefix): its policy"),
    policy: str | None = typer.Option(
        None, "--policy", help="--blackout: a shipped policy (`dct policies`, or a policy folder) on its own recipe, "
        "or on RECIPE; a learning method's name runs its recommended family, every seed, with the mean over seeds",
    ),
    checkpoint: int | None = typer.Option(None, "--checkpoint", help="checkpoint step (default: the last)"),
    overrides: Overrides = None,
    condition: list[StressCondition] | None = typer.Option(
        None, "--condition", help="stress conditions to run (repeatable; default: all)"
    ),
    leader: list[str] | None = typer.Option(
        None, "--leader", help="leaders to drive behind (repeatable; default: the stress leaders and the recipe's eval leaders)"
    ),
    seed: list[int] | None = typer.Option(None, "--seed", help="channel seeds (repeatable; default 0)"),
    safety: SafetySwitch = typer.Option("both", "--safety", help="safety layer: both, on or off"),
    out: Path | None = typer.Option(
        None, "--out", help="also write the rows as JSON here; with --blackout-page: the page's folder"
    ),
    blackout: bool = typer.Option(
        False, "--blackout", help="the blackout suite instead: the test split and the emergency brake under a "
        "total blackout, one from the middle of the brake, a 5 s outage, 50 % and 90 % loss, numpy backend, "
        "each line beside the reference's (--reference) on the same episodes",
    ),
    case: list[BlackoutCase] | None = typer.Option(None, "--case", help="--blackout: cases to run (repeatable; default: all)"),
    episodes: list[EpisodeSet] | None = typer.Option(
        None, "--episodes", help="--blackout: episode sets (repeatable; default: test and brake)"
    ),
    reference: Path = typer.Option(
        REFERENCE_RECIPE, "--reference", help="--blackout: the recipe every line is compared with (tuned ACC)"
    ),
    blackout_page: list[Path] | None = typer.Option(
        None, "--blackout-page", help="render the blackout results page from these rows files (`--blackout --out`'s; "
        "repeatable) into --out: README.md and rows.json, every row; nothing runs",
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    runs_dir: RunsDir = None,
) -> None:
    """Emergency brakes at -3 m/s² (20->0, 20->2, 30->0), stop-and-go from 0 and highway waves, plus the
    recipe's eval leaders, each under: the recipe's channel, a blackout (100 % loss), 60 % bursty loss with
    300 ms extra delay, and an 8 s outage over the brake (stale, then sudden data). Nothing is registered.

    With --blackout: the blackout suite (dct/loops/blackout.py) of the recipe, run or --policy against
    --reference. With --blackout-page ROWS --out DIR: its results page from rows files."""
    import orjson

    from dct.cli.eval_cmd import build_controller
    from dct.cli.progress import step_progress
    from dct.loops.stress import stress_rows, stress_steps

    runs_dir = runs_dir or runs_dir_default()
    with user_errors():
        if blackout_page:
            if out is None:
                raise RecipeError("--blackout-page needs --out DIR: the page's folder")
            if blackout or recipe_file or run or policy:
                raise RecipeError("--blackout-page renders rows files, nothing runs: it takes no RECIPE, --run, "
                                  "--policy or --blackout")
            return _blackout_page(blackout_page, out)
        if policy is not None and not blackout:
            raise RecipeError("--policy runs the blackout suite: add --blackout")
        if blackout:
            if condition or leader or seed or safety.value != "both":
                raise RecipeError("--condition, --leader, --seed and --safety do not apply to --blackout "
                                  "(its cases: --case, its episodes: --episodes)")
            if policy is not None:
                if run is not None or checkpoint is not None:
                    raise RecipeError("--policy runs a shipped policy: it takes no --run or --checkpoint")
                methods = _policy_methods(policy, recipe_file, overrides)
            else:
                recipe, _, source = resolve_source(recipe_file, run, overrides, runs_dir, "--run")
                parent = source.id if source else None
                methods = [(recipe.name, recipe, lambda r: build_controller(r, runs_dir, parent, checkpoint),
                            {"run": parent} if parent else {})]
            command = _blackout_command(recipe_file, run, checkpoint, policy, overrides, case, episodes, reference)
            return _blackout(methods, case, episodes, reference, out, quiet, runs_dir, command)
        recipe, _, source = resolve_source(recipe_file, run, overrides, runs_dir, "--run")
        conditions = tuple(c.value for c in condition) if condition else tuple(STRESS_CONDITIONS)
        parent = source.id if source else None
        seeds = tuple(seed or (0,))
        switch = SAFETY_CHOICES[safety.value]
        total = stress_steps(recipe, conditions, switch, leader, seeds)
        with step_progress(f"stress {recipe.name}", total, quiet) as advance:
            rows = stress_rows(
                recipe, lambda r: build_controller(r, runs_dir, parent, checkpoint), conditions=conditions,
                safety=switch, leaders=leader, seeds=seeds, progress=advance,
            )
    console.print(stress_table(rows))
    if out:
        out.write_bytes(orjson.dumps(rows, option=orjson.OPT_INDENT_2))
        console.print(f"rows -> {out}")


def _policy_methods(name, recipe_file, overrides) -> list[tuple]:
    """(label, recipe, make_controller, row fields) of each policy `--policy NAME|METHOD` names (a method's
    recommended family: every seed), all loaded and checked before anything runs."""
    from dct.cli.common import torch_single_thread
    from dct.loops.validate import check_recipe
    from dct.policies.catalog import family_name, resolve_policies
    from dct.policies.load import load_shipped_controller, policy_recipe

    methods = []
    for p in resolve_policies(name):
        recipe, _ = policy_recipe(p, recipe_file, overrides)
        check_recipe(recipe)
        fields = {"policy": p.name, "family": family_name(p.name), "seed": p.meta.get("seed"), "seeds": 1,
                  "learner": p.meta["method"]}
        methods.append((p.name, recipe, lambda r, p=p: load_shipped_controller(p, r), fields))
    torch_single_thread()
    return methods


def _blackout_command(recipe_file, run, checkpoint, policy, overrides, case, episodes, reference) -> str:
    """The `dct stress --blackout` command line that makes these rows (less --out and -q), for each row's
    `command`: the results page lists it."""
    import shlex

    words = ["dct", "stress", *([str(recipe_file)] if recipe_file else []), "--blackout"]
    words += ["--run", run] if run else []
    words += ["--checkpoint", str(checkpoint)] if checkpoint is not None else []
    words += ["--policy", policy] if policy else []
    for flag, values in (("--set", overrides or []), ("--case", [c.value for c in case or []]),
                         ("--episodes", [e.value for e in episodes or []])):
        words += [w for v in values for w in (flag, v)]
    words += ["--reference", str(reference)] if Path(reference) != REFERENCE_RECIPE else []
    return shlex.join(words)


def _blackout(methods, case, episodes, reference, out, quiet, runs_dir, command) -> None:
    """The blackout suite of `methods` ((label, recipe, make_controller, row fields) each) after the
    reference's line, with the mean over seeds of each policy family that has >= 2; every row but the
    reference's records `command`."""
    import orjson

    from dct.analysis.blackout import with_family_means
    from dct.cli.eval_cmd import build_controller
    from dct.core.recipe import load_recipe
    from dct.loops.blackout import blackout_rows

    ref = load_recipe(reference)
    suite = [(f"reference {ref.name}", ref, lambda r: build_controller(r, runs_dir, None, None)),
             *((label, recipe, make) for label, recipe, make, _ in methods)]
    fields = {label: extra for label, _, _, extra in methods}
    cases = tuple(c.value for c in case) if case else BLACKOUT_CASE_NAMES
    sets = tuple(e.value for e in episodes) if episodes else EPISODE_SET_NAMES
    progress = None if quiet else (lambda what: console.print(f"[dim]{what}[/dim]"))
    rows = blackout_rows(suite, cases=cases, episode_sets=sets, progress=progress)
    rows = with_family_means([r if r["reference"] else {**r, **fields.get(r["method"], {}), "command": command}
                              for r in rows])
    console.print(blackout_table(rows))
    if out:
        out.write_bytes(orjson.dumps(rows, option=orjson.OPT_INDENT_2))
        console.print(f"rows -> {out}")


def _blackout_page(files: list[Path], out: Path) -> None:
    """`dct stress --blackout-page ROWS... --out DIR`: every file read and merged before DIR is written."""
    import orjson

    from dct.core.errors import InputError
    from dct.core.textfile import read_text
    from dct.report.blackout import write_blackout_page

    loaded = []
    for f in files:
        try:
            loaded.append((str(f), orjson.loads(read_text(f, "rows file", error=InputError))))
        except orjson.JSONDecodeError as exc:
            raise InputError(f"{f}: not JSON ({exc})") from None
    page = write_blackout_page(loaded, out, Path.cwd())
    console.print(f"blackout page -> {page}")
