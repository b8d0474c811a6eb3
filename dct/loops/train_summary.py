"""What a training reached, for `dct train`'s end-of-training summary: the final checkpoint's S_i on the
recipe's eval set with its test split, beside the classical references the registry names (TRAIN_SUMMARY:
the dct-tuned PATH CACC of the run's setting, lqr-cacc at its defaults) on the same episodes.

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
from dct.core.errors import DctError
from dct.core.recipe import Recipe, load_recipe
from dct.loops.checkpoint_evals import eval_sets, evaluate_checkpoints
from dct.loops.yardsticks import (
    Contender,
    cache_key,
    cached_runs,
    default_contender,
    evaluate_contenders,
    recipe_contender,
)
from dct.methods import TRAIN_SUMMARY
from dct.record.checkpoint import checkpoint_steps
from dct.registry import Run

# what a tuned recipe must share with the training recipe to stand beside it: the platoon (its radar aside: the
# controller's own), the leaders, the simulator (its env count aside) and the channel and safety layer
_SETTING = ("platoon", "leader", "sim", "channel", "safety")
_NOT_SETTING = {"platoon": ("radar",), "sim": ("envs",)}


def summary_episodes(recipe: Recipe) -> Recipe:
    """The episodes of the summary: the recipe's eval set with its test split (a checkpoint eval's set),
    without the training's SUMO floating-car-data file (an evaluation would overwrite it)."""
    if recipe.sim.sumo.fcd_path:
        sim = recipe.sim.model_copy(update={"sumo": recipe.sim.sumo.model_copy(update={"fcd_path": None})})
        recipe = recipe.model_copy(update={"sim": sim})
    return eval_sets(recipe, stress=False)[EVAL_SET]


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


def _setting(recipe: Recipe) -> dict:
    data = recipe.model_dump(mode="json")
    data["sim"]["sumo"].pop("fcd_path", None)  # where SUMO writes its trace, not what it simulates
    return {k: {f: v for f, v in data[k].items() if f not in _NOT_SETTING.get(k, ())} for k in _SETTING}


def tuned_recipe(recipe: Recipe, method: str, recipe_dirs: list[Path]) -> tuple[Path, Recipe] | None:
    """The first `dct tune` result (recipes/**/tuned/*.yaml under each folder, in path order) of `method`
    tuned in the recipe's setting (_SETTING), with its path; None where there is none."""
    want = _setting(recipe)
    for folder in recipe_dirs:
        for path in sorted(Path(folder).glob("**/tuned/*.yaml")):
            try:
                own = load_recipe(path)
            except DctError:
                continue  # not a recipe of this version: not a match either
            if own.algo.name == method and _setting(own) == want:
                return path, own
    return None


@dataclass(frozen=True)
class Reference:
    """One classical reference of the summary: the method, how it is set ("tuned" / "default"), what runs
    (None: no tuned recipe of the setting), its eval run once cached or evaluated, and why it has none."""

    method: str
    variant: str
    contender: Contender | None
    run: Run | None = None
    cached: bool = False
    why_missing: str = ""


def cheap_to_evaluate(recipe: Recipe) -> bool:
    """Whether a reference missing from the cache is evaluated for the summary: on the numpy twin only."""
    return recipe.sim.backend == "numpy"


def references(base: Recipe, runs_dir: Path, recipe_dirs: list[Path]) -> list[Reference]:
    """TRAIN_SUMMARY's references on the base episodes, each with its cached eval run where the registry has
    one; those to leave unevaluated (cheap_to_evaluate) and those without a tuned recipe say why."""
    cache = cached_runs(runs_dir)
    out = []
    for method, variant in TRAIN_SUMMARY:
        if variant == "tuned":
            found = tuned_recipe(base, method, recipe_dirs)
            if found is None:
                where = ", ".join(str(d) for d in recipe_dirs) or "no folder"
                out.append(Reference(method, variant, None, why_missing=f"no tuned recipe of this setting under {where} "
                                     "(dct tune makes one)"))  # fmt: skip
                continue
            contender = recipe_contender(base, *found)
        else:
            contender = default_contender(base, method)
        run = cache.get(cache_key(contender))
        why = "" if run is not None or cheap_to_evaluate(base) else "not cached (on SUMO, dct yardsticks evaluates it)"
        out.append(Reference(method, variant, contender, run, cached=run is not None, why_missing=why))
    return out


def evaluate_reference(ref: Reference, runs_dir: Path, progress=None) -> Reference:
    """The reference with its eval run (a `dct yardsticks` run, cached for the next call)."""
    ((_, run, _),) = evaluate_contenders([ref.contender], runs_dir, progress=lambda _c: progress)
    return replace(ref, run=run)
