"""What a training reached, for `dct train`'s end-of-training summary: the final checkpoint's S_i on the
recipe's eval set with its test split, beside the methods every result stands beside (beside_result in
dct.loops.yardsticks: PATH CACC with the shipped gains tuned in the run's setting, lqr-cacc at its defaults)
on the same episodes.

Every number is a registry eval run: the final checkpoint's is a checkpoint eval (`dct checkpoints` shows
it), the references' are the eval runs `dct yardsticks` caches, reused whenever one of the same episodes
exists. A reference not cached is evaluated only on the numpy twin (seconds); on SUMO it is reported
missing, with the `dct yardsticks` call that fills the cache.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from dct.analysis.checkpoint_curve import EVAL_SET, checkpoint_eval_runs, set_summary, set_views
from dct.analysis.loaders import read_metrics
from dct.core.recipe import Recipe
from dct.loops.checkpoint_evals import eval_sets, evaluate_checkpoints
from dct.loops.yardsticks import (
    NO_TUNED,
    Contender,
    beside_result,
    cache_key,
    cached_runs,
    episodes_only,
    evaluate_contenders,
)
from dct.record.checkpoint import checkpoint_steps
from dct.registry import Run


def summary_episodes(recipe: Recipe) -> Recipe:
    """The episodes of the summary: the recipe's eval set with its test split (a checkpoint eval's set),
    without the training's SUMO floating-car-data file (an evaluation would overwrite it)."""
    return eval_sets(episodes_only(recipe), stress=False)[EVAL_SET]


def set_summaries(run: Run) -> dict[str, dict]:
    """An eval run's set_summary per set, `train` (the eval profiles) and `test` (the split): its `mean_s_i`
    is the mean S_i over every CAV, `episodes` how many it averages."""
    return {name: set_summary(view) for name, view in set_views(read_metrics(run), None).items()}


def final_checkpoint_eval(run: Run, runs_dir: Path, base: Recipe, make_controller: Callable[[Recipe, int], object],
                          progress=None) -> tuple[int, Run, bool]:
    """(step, eval run, reused) of the run's last checkpoint on the summary episodes: its newest checkpoint
    eval when one exists, else a new one (evaluate_checkpoints, so the curve and live TensorBoard get it)."""
    step = checkpoint_steps(run)[-1]
    found = checkpoint_eval_runs(runs_dir, run).get((step, EVAL_SET))
    if found is not None:
        return step, found, True
    (made,) = evaluate_checkpoints(run, [step], {EVAL_SET: base}, runs_dir, make_controller, progress=progress)
    return step, made, False


@dataclass(frozen=True)
class Reference:
    """One classical reference of the summary: the method, how it is set ("tuned" / "default"), what runs
    (None: no gains tuned in the setting), its eval run once cached or evaluated, and why it has none."""

    method: str
    variant: str
    contender: Contender | None
    run: Run | None = None
    cached: bool = False
    why_missing: str = ""


def cheap_to_evaluate(recipe: Recipe) -> bool:
    """Whether a reference missing from the cache is evaluated for the summary: on the numpy twin only."""
    return recipe.sim.backend == "numpy"


def references(base: Recipe, runs_dir: Path) -> list[Reference]:
    """The methods beside the result (beside_result) on the base episodes, each with its cached eval run
    where the registry has one; those to leave unevaluated (cheap_to_evaluate) and those without tuned gains
    for the setting say why."""
    cache = cached_runs(runs_dir)
    out = []
    for b in beside_result(base):
        if b.contender is None:
            out.append(Reference(b.method, b.variant, None, why_missing=NO_TUNED))
            continue
        run = cache.get(cache_key(b.contender))
        why = "" if run is not None or cheap_to_evaluate(base) else "not cached (on SUMO, dct yardsticks evaluates it)"
        out.append(Reference(b.method, b.variant, b.contender, run, cached=run is not None, why_missing=why))
    return out


def evaluate_reference(ref: Reference, runs_dir: Path, progress=None) -> Reference:
    """The reference with its eval run (a `dct yardsticks` run, cached for the next call)."""
    ((_, run, _),) = evaluate_contenders([ref.contender], runs_dir, progress=lambda _c: progress)
    return replace(ref, run=run)
