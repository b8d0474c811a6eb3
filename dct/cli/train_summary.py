"""The panel `dct train` prints when a training ends: what the final checkpoint reached beside the classical
references on the same episodes (dct/loops/train_summary.py), how long it took, and where the files are."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import TYPE_CHECKING

from rich import box
from rich.console import Group
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from dct.cli.common import console

if TYPE_CHECKING:
    from dct.core.recipe import Recipe
    from dct.registry import Run

_DASH = "—"


def _duration(seconds: float) -> str:
    minutes, s = divmod(int(round(seconds)), 60)
    hours, m = divmod(minutes, 60)
    return f"{hours} h {m:02d} min" if hours else f"{m} min {s:02d} s" if m else f"{seconds:.1f} s"


def _s_i(sets: dict, name: str) -> str:
    v = (sets.get(name) or {}).get("mean_s_i")
    return _DASH if v is None else f"{v:.4f}"


def _evaluate(run: Run, recipe: Recipe, root: Path) -> tuple[list, list[str]]:
    """The S_i table (final checkpoint, then the references), the lines below it, and the eval runs; runs
    what is missing, each evaluation with its progress bar."""
    from dct.cli.progress import step_progress
    from dct.controllers.factory import build_controller
    from dct.loops.evaluate import total_eval_steps
    from dct.loops.train_summary import (
        evaluate_reference,
        final_checkpoint_eval,
        references,
        set_summaries,
        summary_episodes,
    )
    from dct.methods import label

    base = summary_episodes(recipe)
    total = total_eval_steps(base)
    with step_progress("eval final checkpoint", total) as advance:
        step, ev, reused = final_checkpoint_eval(run, root, base, lambda r, s: build_controller(r, run, s), advance)
    own = set_summaries(ev)
    sizes = ", ".join(f"{name} {s['episodes']}" for name, s in own.items())
    heading = Text(f"all-CAV mean S_i, lower is better (episodes: {sizes})", style="bold")
    table = Table(box=box.SIMPLE_HEAD, pad_edge=False)
    for col in ("method", "as", "train", "test", "eval"):
        table.add_column(col, justify="right" if col in ("train", "test") else "left", overflow="fold")
    table.add_row(Text(label(recipe.algo.name), style="bold"), f"checkpoint {step:,}", _s_i(own, "train"),
                  Text(_s_i(own, "test"), style="bold"), "reused" if reused else "new")  # fmt: skip
    lines, runs, fill, missing = [], [f"{label(recipe.algo.name)} {ev.id}"], [], False
    for ref in references(base, root):
        if ref.run is None and not ref.why_missing:
            with step_progress(f"eval {ref.method} {ref.variant}", total) as advance:
                ref = evaluate_reference(ref, root, advance)
        from_file = ref.contender is not None and ref.contender.source != "default"
        setting = f"{ref.variant}: {ref.contender.recipe.name}" if from_file else ref.variant
        if ref.contender is None:  # no gains tuned in this setting: said in the row, nothing runs
            table.add_row(label(ref.method), ref.why_missing, _DASH, _DASH, _DASH)
            continue
        if ref.run is None:
            table.add_row(label(ref.method), setting, _DASH, _DASH, "missing")
            lines.append(f"{label(ref.method)} {ref.variant}: {ref.why_missing}")
            missing = True
            fill += ["--with", ref.contender.source] if from_file else []
            continue
        sets = set_summaries(ref.run)
        table.add_row(label(ref.method), setting, _s_i(sets, "train"), _s_i(sets, "test"),
                      "cached" if ref.cached else "new")  # fmt: skip
        runs.append(f"{label(ref.method)} {ref.run.id}")
    if missing:
        lines.append(_fill_hint(run, recipe, base, fill, root))
    return [heading, table, *(Text(line, style="dim") for line in lines)], runs


def _fill_hint(run: Run, recipe: Recipe, base: Recipe, fill: list[str], root: Path) -> str:
    """The `dct yardsticks` call that evaluates the missing references on exactly the summary's episodes,
    into the registry `root`."""
    from dct.cli.common import runs_dir_default

    args = ["dct", "yardsticks", str(run.dir / "resolved.yaml"), *fill]
    if Path(root).resolve() != Path(runs_dir_default()).resolve():
        args += ["--runs-dir", str(root)]
    if base.eval.splits != recipe.eval.splits:
        args += ["--set", f"eval.splits=[{', '.join(base.eval.splits)}]"]
    if recipe.sim.sumo.fcd_path:  # the training's FCD file is no part of the episodes (summary_episodes)
        args += ["--set", "sim.sumo.fcd_path=null"]
    return "fill the cache with: " + shlex.join(args)


def print_summary(run: Run, recipe: Recipe, root: Path, *, steps: tuple[int, int], wall_s: float,
                  tensorboard: bool, evaluate: bool) -> None:
    """The end-of-training panel. `steps`: (first, last) env step of this process's training, `wall_s` its
    wall time; `evaluate` off (or a run that did not finish) leaves the S_i out, saying how to get them."""
    parts: list = []
    eval_runs: list[str] = []
    if run.status == "done" and evaluate:
        from dct.core.errors import DctError

        try:
            shown, eval_runs = _evaluate(run, recipe, root)
            parts += shown
        except DctError as exc:  # the training stands; only its summary lacks the numbers
            parts.append(Text(f"not evaluated: {exc}", style="red"))
    else:
        why = "--no-eval" if run.status == "done" else f"the run is {run.status}"
        parts.append(Text(f"not evaluated ({why}): dct eval --run {run.id}", style="dim"))
    first, last = steps
    trained = last - first
    rate = f", {trained / wall_s:,.0f} env steps/s" if trained > 0 and wall_s > 0 else ""
    facts = Table.grid(padding=(0, 2))
    facts.add_column(style="bold")
    facts.add_column(overflow="fold")
    facts.add_row("trained", f"{first:,} → {last:,} env steps in {_duration(wall_s)}{rate}")
    facts.add_row("run", str(run.dir))
    facts.add_row("log", str(run.log_segments()[-1] if run.log_segments() else run.log_path))
    if tensorboard:
        from dct.record.tensorboard import TENSORBOARD_FOLDER

        facts.add_row("tensorboard", f"{run.dir / TENSORBOARD_FOLDER}  (tensorboard --logdir {root})")
    for i, line in enumerate(eval_runs):
        facts.add_row("eval runs" if i == 0 else "", line)
    facts.add_row("policy", f"the checkpoints attached to the log; dct policies export {run.id} --name NAME "
                  "ships the last")  # fmt: skip
    facts.add_row("figures", f"dct curves {run.id} draws them in {run.dir / 'figures'}")
    facts.add_row("next", f"dct checkpoints {run.id} · dct eval --run {run.id} --checkpoint all")
    console.print(Panel(Group(*parts, Text(""), facts), title=f"[bold]{recipe.name}[/] {run.id}: {run.status}",
                        title_align="left", expand=False))  # fmt: skip
