"""Evaluating a set of a training run's checkpoints: one ordinary eval run per checkpoint and eval set."""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from dct.analysis.checkpoint_curve import EVAL_SET, SET_TAG, STRESS_SET, curve_rows
from dct.core.errors import CheckpointError
from dct.core.recipe import Recipe
from dct.data.splits import TEST_SPLIT
from dct.loops.evaluate import ProgressFn, evaluate, total_eval_steps
from dct.loops.stress import STRESS_LEADER_NAMES, stress_recipe
from dct.record.tensorboard import TENSORBOARD_FOLDER, checkpoint_eval_scalars, write_checkpoint_evals
from dct.registry import Run

CHECKPOINT_SYNTAX = (
    "STEP (one checkpoint), `all`, or a range FIRST:LAST of env steps, both ends included and either one "
    "optional (100000: is every checkpoint from 100k steps on, :50000 up to 50k); a step may end in k or M (100k)"
)
_STEP = re.compile(r"^(\d+(?:_\d+)*)([kKM]?)$")


@dataclass(frozen=True)
class CheckpointSelection:
    """Which checkpoints: from `first` to `last` env steps (None: open end); `single` is one named STEP."""

    first: int | None = None
    last: int | None = None
    single: bool = False

    def pick(self, available: Sequence[int]) -> list[int]:
        """The available checkpoint steps this selection takes, ascending."""
        return sorted(s for s in available if (self.first is None or s >= self.first) and (self.last is None or s <= self.last))


def _step(text: str, whole: str) -> int:
    m = _STEP.match(text.strip())
    if not m:
        raise CheckpointError(f"--checkpoint {whole!r}: {text.strip()!r} is not a step count; use {CHECKPOINT_SYNTAX}")
    scale = {"": 1, "k": 1_000, "K": 1_000, "M": 1_000_000}[m.group(2)]
    return int(m.group(1).replace("_", "")) * scale


def parse_checkpoints(text: str) -> CheckpointSelection:
    """`all`, `STEP` or `FIRST:LAST` (see CHECKPOINT_SYNTAX); anything else is CheckpointError (exit 2)."""
    whole = text.strip()
    if whole.lower() == "all":
        return CheckpointSelection()
    if ":" not in whole:
        step = _step(whole, text)
        return CheckpointSelection(step, step, single=True)
    if whole.count(":") > 1:
        raise CheckpointError(f"--checkpoint {text!r}: one colon at most; use {CHECKPOINT_SYNTAX}")
    lo, hi = whole.split(":")
    first = _step(lo, text) if lo.strip() else None
    last = _step(hi, text) if hi.strip() else None
    if first is not None and last is not None and first > last:
        raise CheckpointError(f"--checkpoint {text!r}: the range ends ({last:,}) before it starts ({first:,})")
    return CheckpointSelection(first, last)


def require_training_run(run: Run) -> Run:
    """The run itself when it is a training run; CheckpointError naming its training run otherwise."""
    if run.info.get("kind") != "train":
        parent = f" (its training run: {run.info['parent']})" if run.info.get("parent") else ""
        raise CheckpointError(f"run {run.id} is not a training run: it has no checkpoints{parent}")
    return run


def select_checkpoints(run: Run, available: Sequence[int], selection: CheckpointSelection) -> list[int]:
    """The steps to evaluate; CheckpointError naming what the run has when the selection takes none."""
    steps = selection.pick(available)
    if not steps:
        have = ", ".join(f"{s:,}" for s in available) or "none"
        raise CheckpointError(f"run {run.id}: no checkpoint in the selected range (it has: {have})")
    return steps


def eval_sets(recipe: Recipe, stress: bool = True) -> dict[str, Recipe]:
    """What each checkpoint is evaluated on: the recipe's eval set with the test split added (the
    training profiles stay its headline), and unless `stress` is off the stress leaders on the recipe's
    own channel (the nominal condition of dct/loops/stress.py, the recipe's safety layer setting)."""
    splits = recipe.eval.splits if TEST_SPLIT in recipe.eval.splits else [*recipe.eval.splits, TEST_SPLIT]
    sets = {EVAL_SET: recipe.model_copy(update={"eval": recipe.eval.model_copy(update={"splits": splits})})}
    if stress:
        sets[STRESS_SET] = stress_recipe(
            recipe, "nominal", recipe.safety.enabled, leaders=STRESS_LEADER_NAMES, seeds=recipe.eval.seeds
        )
    return sets


def checkpoint_eval_steps(sets: dict[str, Recipe], n_checkpoints: int) -> int:
    """Platoon steps the whole set of evaluations runs (for a progress bar)."""
    return n_checkpoints * sum(total_eval_steps(r) for r in sets.values())


def evaluate_checkpoints(
    source: Run, steps: Sequence[int], sets: dict[str, Recipe], runs_dir: Path,
    make_controller: Callable[[Recipe, int], object], *, progress: ProgressFn | None = None,
    on_start: Callable[[int, str], None] | None = None, on_done: Callable[[int, str, Run], None] | None = None,
) -> list[Run]:
    """For every step and set, one eval run (dct.loops.evaluate.evaluate, every step logged) of the policy
    `make_controller(recipe, step)`, its parent the training run, tagged with the set (SET_TAG) and
    holding the checkpoint step in run.json `checkpoint`. on_start / on_done see each (step, set). A
    training run with live TensorBoard events (`dct train --tensorboard`) gets each checkpoint's S_i there
    as soon as its sets are evaluated (live_tensorboard)."""
    runs = []
    for step in steps:
        for name, recipe in sets.items():
            if on_start:
                on_start(step, name)
            controller = make_controller(recipe, step)
            run = evaluate(recipe, runs_dir, controller, parent=source.id, tags={SET_TAG: name}, progress=progress)
            runs.append(run)
            if on_done:
                on_done(step, name, run)
        live_tensorboard(runs_dir, source)
    return runs


def live_tensorboard(runs_dir: Path, source: Run) -> int:
    """The S_i of every checkpoint eval of `source` rewritten below its live TensorBoard events
    (runs/<id>/tensorboard/checkpoint_evals), where it has them; returns the scalars written (0: none)."""
    folder = source.dir / TENSORBOARD_FOLDER
    if not folder.is_dir():
        return 0
    return write_checkpoint_evals(folder, checkpoint_eval_scalars(curve_rows(runs_dir, source)))
