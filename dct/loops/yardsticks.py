"""`dct yardsticks`: contenders and the yardsticks evaluated on the same episodes, each run cached in the registry.

The episodes are the base recipe's: its eval profiles, splits, seeds, leader windows, channel, platoon
and simulator. A contender is a recipe (its `algo` section, and `platoon.radar`, the information it
drives with, move into the base recipe) or a shipped policy (run on the base recipe with the policy's
algo and radar; its networks must fit). The yardsticks join every table: lqr-cacc and dmpc-cacc at their
defaults, and the two oracles. Each evaluation is an ordinary eval run tagged `yardstick_key` (a hash of
the resolved recipe it ran and the policy it ran), so a later call on the same episodes reuses it.

Every result stands beside the methods of dct.methods.BESIDE_RESULT (tuned PATH CACC, lqr-cacc at its
defaults) on its own episodes: `beside_result` gives them, for `dct eval`'s tables and `dct train`'s
end-of-training panel alike. A tuned method runs with the gains of the shipped `dct tune` result
(dct/data/tuned/, which recipes/tuned/ and recipes/paper/tuned/ link to) tuned in the result's setting
(SETTING), as `dct yardsticks --with` that file runs it; where none was tuned in that setting the row says
so and nothing runs. An untuned method runs as `dct yardsticks`' default row. The same episodes give the
same cache key in every command.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import orjson

from dct.core.errors import DctError, RecipeError
from dct.core.recipe import Recipe, load_recipe, parse_yaml, recipe_from_dict, recipe_to_yaml
from dct.loops.evaluate import evaluate
from dct.methods import BESIDE_RESULT, BOUND, YARDSTICKS
from dct.registry import Run, find_run, list_runs


@dataclass(frozen=True)
class Contender:
    """One row-to-be: what runs (a recipe on the base episodes, or a shipped policy) and where it came from."""

    recipe: Recipe
    source: str  # the recipe file, the policy's name, or "default" for a yardstick at its defaults
    policy: str | None = None


def on_episodes(base: Recipe, algo: dict, radar: bool, name: str) -> Recipe:
    """The base recipe's episodes driven by `algo` with `radar` (what the method senses)."""
    data = base.model_dump(mode="json")
    data["algo"] = algo
    data["platoon"]["radar"] = radar
    data["name"] = name
    return recipe_from_dict(data, source=f"{name} on the episodes of {base.name}")


def default_contender(base: Recipe, method: str) -> Contender:
    """A registry method at its defaults, with radar, on the base episodes."""
    return Contender(on_episodes(base, {"name": method}, True, f"{base.name}-{method}"), "default")


def recipe_contender(base: Recipe, path: Path, own: Recipe) -> Contender:
    """The classical controller of the recipe `own` (read from `path`) on the base episodes: its algo section
    and radar setting, its name."""
    if own.is_learning:
        raise RecipeError(f"{path}: a learning recipe needs its trained policy: pass --policy NAME instead")
    return Contender(on_episodes(base, own.algo.model_dump(mode="json"), own.platoon.radar, own.name), str(path))


def contenders(base: Recipe, recipe_files: list[Path], policies: list[str]) -> list[Contender]:
    """The yardsticks at their defaults, then every recipe and policy given, each on the base episodes (a
    learning method's name stands for its recommended family, every seed)."""
    from dct.core.errors import PolicyError
    from dct.policies.catalog import resolve_policies
    from dct.policies.compat import incompatibilities
    from dct.policies.load import policy_recipe

    out = [default_contender(base, m) for m in YARDSTICKS]
    out += [recipe_contender(base, path, load_recipe(path)) for path in recipe_files]
    for policy in (p for name in policies for p in resolve_policies(name)):
        own, _ = policy_recipe(policy)
        recipe = on_episodes(base, own.algo.model_dump(mode="json"), own.platoon.radar, policy.name)
        problems = incompatibilities(own, recipe)
        if problems:
            raise PolicyError(f"policy {policy.name} does not fit the episodes of {base.name}: {'; '.join(problems)}")
        out.append(Contender(recipe, policy.name, policy.name))
    return out


def episodes_only(base: Recipe) -> Recipe:
    """The base recipe without what would make a yardstick's run write beside its own log (SUMO's FCD)."""
    if not base.sim.sumo.fcd_path:
        return base
    sumo = base.sim.sumo.model_copy(update={"fcd_path": None})
    return base.model_copy(update={"sim": base.sim.model_copy(update={"sumo": sumo})})


# the shipped `dct tune` results a tuned row takes its gains from (package data: no recipes/ checkout needed)
TUNED_DIRS: tuple[Path, ...] = (Path(str(resources.files("dct.data") / "tuned")),)
# what a tuned recipe must share with a result to stand beside it: the platoon (its radar aside: the
# controller's own), the simulator (its env count and SUMO's FCD file aside: how many run at once, where a
# trace goes), the channel and the safety layer. The leaders are not part of it: they are the episodes,
# which every row shares with the result anyway.
SETTING = ("platoon", "sim", "channel", "safety")
_NOT_SETTING = {"platoon": ("radar",), "sim": ("envs",)}
NO_TUNED = "no tuned gains for this setting"


def setting_of(recipe: Recipe) -> dict:
    """The recipe's setting (SETTING): what tuned gains are tuned for."""
    data = recipe.model_dump(mode="json")
    data["sim"]["sumo"].pop("fcd_path", None)
    return {k: {f: v for f, v in data[k].items() if f not in _NOT_SETTING.get(k, ())} for k in SETTING}


def tuned_recipe(recipe: Recipe, method: str, folders: tuple[Path, ...] | None = None) -> tuple[Path, Recipe] | None:
    """The first `dct tune` result (*.yaml in each folder, default TUNED_DIRS, in name order) of `method`
    tuned in the recipe's setting (setting_of), with its path; None where there is none."""
    want = setting_of(recipe)
    for folder in TUNED_DIRS if folders is None else folders:
        for path in sorted(Path(folder).glob("*.yaml")):
            try:
                own = load_recipe(path)
            except DctError:
                continue  # not a recipe of this version: not a match either
            if own.algo.name == method and setting_of(own) == want:
                return path, own
    return None


@dataclass(frozen=True)
class Beside:
    """One method a result stands beside: how it is set ("tuned" / "default") and what runs (None: no
    gains tuned in the result's setting)."""

    method: str
    variant: str
    contender: Contender | None


def beside_result(base: Recipe, folders: tuple[Path, ...] | None = None) -> list[Beside]:
    """The methods of dct.methods.BESIDE_RESULT on the base recipe's episodes: a tuned one with the gains
    of its tuned recipe of the base's setting (tuned_recipe over `folders`), run as `dct yardsticks --with`
    that file runs it, or no contender where there is none; a default one as `dct yardsticks`' default row."""
    base = episodes_only(base)
    out = []
    for method, variant in BESIDE_RESULT:
        if variant == "tuned":
            found = tuned_recipe(base, method, folders)
            out.append(Beside(method, variant, None if found is None else recipe_contender(base, *found)))
        else:
            out.append(Beside(method, variant, default_contender(base, method)))
    return out


def cached_bound(base: Recipe, cache: dict[str, Run]) -> Run | None:
    """The perfect-preview bound's eval run on the base recipe's episodes from `cache` (cached_runs), where
    `dct yardsticks` or `dct oracle` has computed it; None otherwise (never computed here: a QP per episode)."""
    from dct.loops.oracle import oracle_recipe

    base = episodes_only(base)
    keys = (_key(recipe_to_yaml(on_episodes(base, {"name": BOUND}, True, f"{base.name}-{BOUND}")), None),
            _key(recipe_to_yaml(oracle_recipe(base, BOUND)), None))
    return next((cache[k] for k in keys if k in cache), None)


def _without_nulls(node):
    """A field at null is a field at its unset default: a field added later reads null in old runs' absence."""
    if isinstance(node, dict):
        return {k: _without_nulls(v) for k, v in node.items() if v is not None}
    return [_without_nulls(v) for v in node] if isinstance(node, list) else node


def _key(resolved_yaml: str, policy: str | None) -> str:
    """What an eval run computed: its resolved recipe without `train` (an evaluation never reads it),
    `record` (what is logged, not what happens) and `sim.kernel` (numpy or numba: the same numbers), nulls
    dropped, and the policy it ran; so a field added to those sections later does not hide the runs made
    before it."""
    data = _without_nulls(parse_yaml(resolved_yaml, source="resolved.yaml"))
    data.pop("train", None)
    data.pop("record", None)
    data.get("sim", {}).pop("kernel", None)  # who computes the step: the same numbers either way (test_kernel)
    text = orjson.dumps(data, option=orjson.OPT_SORT_KEYS).decode() + f"\npolicy: {policy or ''}\n"
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def cache_key(c: Contender) -> str:
    """The registry tag naming what an eval run computed (see _key)."""
    return _key(recipe_to_yaml(c.recipe), c.policy)


def cached_runs(runs_dir: Path) -> dict[str, Run]:
    """Done eval runs that dct yardsticks (or dct eval's yardstick rows, or dct oracle) made, by what they
    computed (the newest where two share one); the key is recomputed from each run's resolved.yaml, so it
    follows _key, not the tag of the day it ran."""
    out: dict[str, Run] = {}
    for info in reversed(list_runs(runs_dir, status="done", kind="eval")) if Path(runs_dir).is_dir() else []:
        tags = info.get("tags") or {}
        if "yardstick_key" in tags or "oracle_for" in tags:
            run = find_run(runs_dir, info["id"])
            if (run.dir / "metrics.json").exists():
                out[_key((run.dir / "resolved.yaml").read_text(encoding="utf-8"), tags.get("policy"))] = run
    return out


def evaluate_contenders(
    items: list[Contender], runs_dir: Path, *, progress: Callable[[Contender], Callable[[int], None] | None] | None = None,
    on_cached: Callable[[Contender, Run], None] | None = None,
) -> list[tuple[Contender, Run, dict]]:
    """(contender, its eval run, metrics.json) for each; runs already in the registry are reused."""
    from dct.controllers.factory import classical_controller
    from dct.loops.oracle import record_preview
    from dct.policies.catalog import find_policy
    from dct.policies.load import load_shipped_controller

    cache = cached_runs(runs_dir)
    out = []
    for c in items:
        key = cache_key(c)
        run = cache.get(key)
        if run is not None:
            if on_cached:
                on_cached(c, run)
        else:
            if c.policy is not None:
                controller = load_shipped_controller(find_policy(c.policy), c.recipe)
            else:
                controller = classical_controller(c.recipe.algo, c.recipe.platoon)
            tags = {"yardstick_key": key, **({"policy": c.policy} if c.policy else {})}
            run = evaluate(c.recipe, runs_dir, controller, progress=progress(c) if progress else None, tags=tags)
            if getattr(controller, "solutions", None):
                record_preview(run, controller)
        out.append((c, run, orjson.loads((run.dir / "metrics.json").read_bytes())))
    return out
