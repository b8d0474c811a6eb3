"""Stress suite: any controller over emergency-brake leaders x radio failures, with the safety layer on and off."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the recipe models and the leaders (numpy) load when a suite runs: `dct --help` reads
    from dct.core.recipe import Recipe  # only STRESS_CONDITIONS

# 60 % average loss in bursts: stationary bad share 0.15 / (0.15 + 0.10) = 0.6, bursts of 1 s on average
_BURSTY = "{kind: gilbert-elliott, p_good_to_bad: 0.15, p_bad_to_good: 0.10, loss_good: 0.0, loss_bad: 1.0}"
# every packet lost from 10 s to 18 s: the brakes of the stress leaders start at 15 s, so the followers hold
# stale data through the first seconds of the brake, then fresh data arrives all at once
_STALE_FROM_STEP, _STALE_STEPS = 100, 80

STRESS_CONDITIONS: dict[str, tuple[str, ...]] = {
    "nominal": (),
    "blackout": ("channel.impair.loss={kind: bernoulli, p: 1.0}",),
    "bursty60-300ms": (f"channel.impair.loss={_BURSTY}", "channel.impair.delay={kind: constant, ms: 300}"),
    "stale-then-sudden": (
        f"channel.impair.loss={{kind: outage, outage_from_step: {_STALE_FROM_STEP}, outage_steps: {_STALE_STEPS}}}",
    ),
}


def _stress_leader_names() -> tuple[str, ...]:
    from dct.data.leaders import STRESS_LEADERS

    return tuple(STRESS_LEADERS)


def __getattr__(name: str):
    # STRESS_LEADER_NAMES loads dct.data.leaders only when asked for
    if name == "STRESS_LEADER_NAMES":
        return _stress_leader_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def stress_recipe(
    recipe: Recipe, condition: str, safety: bool, leaders: Sequence[str] | None = None,
    seeds: Sequence[int] = (0,), backend: str | None = None,
) -> Recipe:
    """The recipe evaluated on one stress condition: its channel impaired, the stress leaders (plus its own
    eval leaders unless `leaders` is given), full 60 s windows from their start."""
    from dct.core.recipe import apply_overrides, recipe_from_dict

    data = recipe.model_dump(mode="json")
    profiles = list(leaders) if leaders is not None else [*_stress_leader_names(), *recipe.eval.profiles]
    window = min(recipe.leader.window_steps, 600)  # a stress leader is 60 s long
    overrides = [
        *STRESS_CONDITIONS[condition],
        f"safety.enabled={'true' if safety else 'false'}",
        f"leader.window_steps={window}",
        "eval.offset_steps=0",
        f"eval.profiles=[{', '.join(profiles)}]",
        "eval.splits=[]",  # the suite is its leaders (stress_steps counts them), not also the recipe's test split
        f"eval.seeds=[{', '.join(str(s) for s in seeds)}]",
        f"name={recipe.name[:40]}-stress-{condition}",
        "record.every_step=true",
        *([f"sim.backend={backend}"] if backend else []),
    ]
    return recipe_from_dict(apply_overrides(data, overrides), source=f"stress {condition}")


@dataclass
class SummaryCollector:
    """A recorder that keeps only the /train/episode summaries (each carries the episode's metrics)."""

    episodes: list[dict]

    def write_step(self, arrays, log_ns: int) -> None:
        pass

    def write(self, topic: str, message: dict, log_ns: int) -> None:
        if topic == "/train/episode":
            self.episodes.append(message)


def _finite(values) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(v)]


def summarise(episodes: list[dict]) -> dict:
    """Worst case over a condition's episodes: collisions, collided episodes, min gap, min TTC, intervention %."""
    metric = lambda name: [v for ep in episodes for v in ep["metrics"].get(name, [])]  # noqa: E731
    gaps, ttcs = _finite(metric("min_gap_m")), _finite(metric("min_ttc_s"))
    rates = _finite(metric("safety_intervention_rate"))
    return {
        "episodes": len(episodes),
        "collisions": int(sum(_finite(metric("collisions")))),
        "collided_episodes": sum(1 for ep in episodes if ep["collisions"] > 0),
        "min_gap_m": min(gaps) if gaps else None,
        "min_ttc_s": min(ttcs) if ttcs else None,  # None: no CAV ever closed in on its predecessor
        "intervention_pct": 100.0 * sum(rates) / len(rates) if rates else None,
        "max_intervention_pct": 100.0 * max(rates) if rates else None,
    }


def stress_rows(
    recipe: Recipe, make_controller: Callable[[Recipe], object], *, label: str | None = None,
    conditions: Sequence[str] = tuple(STRESS_CONDITIONS), safety: Sequence[bool] = (True, False),
    leaders: Sequence[str] | None = None, seeds: Sequence[int] = (0,), backend: str | None = None,
    progress: Callable[[int], None] | None = None, keep_episodes: bool = False,
) -> list[dict]:
    """One row per (condition, safety on/off): the method's worst case over the suite's episodes.

    `make_controller(recipe)` builds a fresh controller for a condition's recipe. Nothing is written
    to the registry. Rows: method, condition, safety, summarise(...) fields, and the per-episode
    worst values under "per_leader" (profile -> collisions, min gap); `keep_episodes` adds each
    episode's record (profile, per-CAV metrics) under "records".
    """
    from dct.loops.evaluate import run_episodes

    rows = []
    for condition, on, r in stress_suite(recipe, conditions, safety, leaders, seeds, backend):
        collector = SummaryCollector([])
        run_episodes(r, make_controller(r), collector, progress)
        per_leader: dict[str, dict] = {}
        for ep in collector.episodes:  # several seeds drive each leader: sum the collisions, keep the worst gap
            worst = per_leader.setdefault(ep["profile"], {"collisions": 0, "min_gap_m": None})
            worst["collisions"] += int(sum(_finite(ep["metrics"]["collisions"])))
            gaps = _finite(ep["metrics"]["min_gap_m"]) + ([worst["min_gap_m"]] if worst["min_gap_m"] is not None else [])
            worst["min_gap_m"] = min(gaps, default=None)
        rows.append({
            "method": label or recipe.name, "condition": condition, "safety": on,
            **summarise(collector.episodes), "per_leader": per_leader,
            **({"records": collector.episodes} if keep_episodes else {}),
        })
    return rows


def stress_suite(
    recipe: Recipe, conditions: Sequence[str], safety: Sequence[bool], leaders: Sequence[str] | None = None,
    seeds: Sequence[int] = (0,), backend: str | None = None,
) -> Iterator[tuple[str, bool, Recipe]]:
    """(condition, safety on, its stress_recipe) for every row of the suite, in row order."""
    for condition in conditions:
        for on in safety:
            yield condition, on, stress_recipe(recipe, condition, on, leaders, seeds, backend)


def stress_steps(recipe: Recipe, conditions: Sequence[str], safety: Sequence[bool],
                 leaders: Sequence[str] | None, seeds: Sequence[int]) -> int:
    """Platoon steps stress_rows runs with the same arguments (for a progress bar)."""
    from dct.loops.evaluate import total_eval_steps

    return sum(total_eval_steps(r) for _, _, r in stress_suite(recipe, conditions, safety, leaders, seeds))
