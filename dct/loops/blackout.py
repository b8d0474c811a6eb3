"""Blackout suite: how each controller degrades when V2V dies, against tuned ACC on the same episodes.

Two episode sets: the test split (its 42 NGSIM leaders, channel seed 0) and the emergency brake
(stress-brake-20-2: 20 -> 2 m/s at -3 m/s² from 15 s, channel seeds 0-2). Each case replaces the
recipe's impairment loss (the base channel model stays):

- total: every packet lost;
- brake-blackout: every packet lost from 18 s on, the middle of the emergency brake (15-21 s);
- outage-5s: every packet lost from 20 s to 25 s, then the radio is back; the same episodes with no
  outage (an outage of 0 steps, which draws nothing, so the base channel's draws are the same) give the
  radio-on spacing error that the re-convergence time is measured against;
- loss50, loss90: Bernoulli loss of 50 % and 90 % of the packets.

Re-convergence (outage-5s): d(t) = max over CAVs of |ε_i(t) - ε_i^on(t)|, the spacing error's departure
from the same controller's radio-on run; it is back at the last instant after the outage at which d
exceeds 10 % of the radio-on run's largest per-CAV RMS spacing error plus 0.05 m (RECONVERGE_*), counted
from the end of the outage; None when it is still out at the end of the episode.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from dct.analysis.blackout import RATIO_KEYS, ratio
from dct.core.recipe import Recipe, apply_overrides, recipe_from_dict
from dct.loops.stress import SummaryCollector

BRAKE_LEADER = "stress-brake-20-2"
BRAKE_MID_STEP = 180  # the brake runs 15-21 s at 0.1 s steps
OUTAGE_FROM_STEP, OUTAGE_STEPS = 200, 50
RECONVERGE_SHARE, RECONVERGE_FLOOR_M = 0.10, 0.05
_FOREVER_STEPS = 1_000_000


def _loss(spec: str) -> str:
    return f"channel.impair.loss={spec}"


def _outage(from_step: int, steps: int) -> str:
    return _loss(f"{{kind: outage, outage_from_step: {from_step}, outage_steps: {steps}}}")


BLACKOUT_CASES: dict[str, tuple[str, ...]] = {
    "total": (_loss("{kind: bernoulli, p: 1.0}"),),
    "brake-blackout": (_outage(BRAKE_MID_STEP, _FOREVER_STEPS),),
    "outage-5s": (_outage(OUTAGE_FROM_STEP, OUTAGE_STEPS),),
    "loss50": (_loss("{kind: bernoulli, p: 0.5}"),),
    "loss90": (_loss("{kind: bernoulli, p: 0.9}"),),
}
_RADIO_ON_OUTAGE = (_outage(OUTAGE_FROM_STEP, 0),)  # outage-5s's pair: the same draws, no packet lost

EPISODE_SETS: dict[str, tuple[str, ...]] = {
    "test": ("eval.profiles=[]", "eval.splits=[test]", "eval.seeds=[0]"),
    "brake": (f"eval.profiles=[{BRAKE_LEADER}]", "eval.splits=[]", "eval.seeds=[0, 1, 2]",
              "leader.window_steps=600", "eval.offset_steps=0"),
}


def blackout_recipe(recipe: Recipe, case: str, episodes: str, backend: str | None = "numpy",
                    radio_on: bool = False, narrow: Sequence[str] = ()) -> Recipe:
    """The recipe of one blackout case on one episode set (radio_on: outage-5s's pair without the outage;
    narrow: further overrides after the set's, e.g. eval.seeds=[0] for one episode of the brake)."""
    overrides = [
        *(_RADIO_ON_OUTAGE if radio_on else BLACKOUT_CASES[case]),
        *EPISODE_SETS[episodes],
        *narrow,
        f"name={recipe.name[:40]}-blackout-{case}",
        *([f"sim.backend={backend}"] if backend else []),
    ]
    return recipe_from_dict(apply_overrides(recipe.model_dump(mode="json"), overrides), source=f"blackout {case}")


def _run(recipe: Recipe, make_controller: Callable[[Recipe], object]) -> tuple[list[dict], list]:
    from dct.loops.evaluate import run_episodes

    collector, traces = SummaryCollector([]), []
    run_episodes(recipe, make_controller(recipe), collector, on_trace=traces.append)
    return collector.episodes, traces


def reconverge_s(errors: np.ndarray, errors_on: np.ndarray, end_step: int, dt_s: float) -> float | None:
    """Seconds from `end_step` (the outage's end) until the spacing errors (T, N-1) are back at the radio-on
    run's (module doc); None when they are not back by the end of the episode."""
    n = min(len(errors), len(errors_on))
    if n <= end_step:
        return None
    err, on = np.nan_to_num(errors[:n]), np.nan_to_num(errors_on[:n])
    tolerance = RECONVERGE_SHARE * float(np.max(np.sqrt(np.mean(on**2, axis=0)))) + RECONVERGE_FLOOR_M
    away = np.max(np.abs(err - on), axis=1) > tolerance
    after = np.flatnonzero(away[end_step:])
    if len(after) == 0:
        return 0.0
    last = end_step + int(after[-1])
    if last == n - 1:
        return None
    return (last + 1 - end_step) * dt_s


def outage_reconverge_s(recipe: Recipe, make_controller: Callable[[Recipe], object], episodes: str,
                        backend: str | None = "numpy", narrow: Sequence[str] = (),
                        traces: list | None = None) -> list[float | None]:
    """Per episode of outage-5s on `episodes`: the re-convergence time (reconverge_s) after the outage, against
    the same controller's radio-on run of the same episodes. traces: the outage run's, when already run."""
    if traces is None:
        _, traces = _run(blackout_recipe(recipe, "outage-5s", episodes, backend, narrow=narrow), make_controller)
    _, traces_on = _run(blackout_recipe(recipe, "outage-5s", episodes, backend, radio_on=True, narrow=narrow),
                        make_controller)
    end = OUTAGE_FROM_STEP + OUTAGE_STEPS
    return [reconverge_s(tr.spacing_error_m[:, 1:], on.spacing_error_m[:, 1:], end, recipe.platoon.dt_s)
            for tr, on in zip(traces, traces_on, strict=True)]


def _cav_mean(values: list[list[float | None]]) -> list[float | None]:
    """Per-CAV mean over episodes of a metric (episodes x CAVs), None where no finite value."""
    out = []
    for cav in zip(*values, strict=True):
        finite = [float(v) for v in cav if v is not None and math.isfinite(v)]
        out.append(sum(finite) / len(finite) if finite else None)
    return out


def summarise_case(episodes: list[dict], reconverge: list[float | None] | None = None) -> dict:
    """The table's figures of one (method, case, episode set): S_i (all-CAV mean), worst-CAV RMS jerk,
    min gap, collisions and (outage-5s) the worst re-convergence time."""
    metric = lambda name: [ep["metrics"][name] for ep in episodes]  # noqa: E731
    s_i = [v for v in _cav_mean(metric("string_stability")) if v is not None]
    jerk = [v for v in _cav_mean(metric("rms_jerk_mps3")) if v is not None]
    gaps = [float(v) for ep in metric("min_gap_m") for v in ep if v is not None and math.isfinite(v)]
    row = {
        "episodes": len(episodes),
        "s_i": sum(s_i) / len(s_i) if s_i else None,
        "worst_rms_jerk_mps3": max(jerk) if jerk else None,
        "min_gap_m": min(gaps) if gaps else None,
        "collisions": int(sum(ep["collisions"] for ep in episodes)),
    }
    if reconverge is not None:
        row["reconverge_s"] = None if any(r is None for r in reconverge) else max(reconverge, default=0.0)
        row["not_reconverged"] = sum(r is None for r in reconverge)
    return row


def blackout_rows(
    methods: Sequence[tuple[str, Recipe, Callable[[Recipe], object]]], *,
    cases: Sequence[str] = tuple(BLACKOUT_CASES), episode_sets: Sequence[str] = tuple(EPISODE_SETS),
    backend: str | None = "numpy", progress: Callable[[str], None] | None = None,
) -> list[dict]:
    """One row per (episode set, case, method): summarise_case's figures and each method's ratio to the
    first method's (the reference, tuned ACC, its row marked `reference: true`) on the same episodes.

    methods: (label, recipe, make_controller) with make_controller(recipe) a fresh controller for a case's
    recipe. Nothing is written to the registry."""
    rows = []
    for episodes in episode_sets:
        for case in cases:
            reference: dict | None = None
            for label, recipe, make_controller in methods:
                if progress:
                    progress(f"{episodes} {case} {label}")
                r = blackout_recipe(recipe, case, episodes, backend)
                summaries, traces = _run(r, make_controller)
                reconverge = None
                if case == "outage-5s":
                    reconverge = outage_reconverge_s(recipe, make_controller, episodes, backend, traces=traces)
                row = {"episodes_set": episodes, "case": case, "method": label, "sensors": recipe.senses,
                       "reference": reference is None, **summarise_case(summaries, reconverge)}
                if reference is None:
                    reference = row
                row["ratio"] = {k: ratio(row.get(k), reference.get(k)) for k in RATIO_KEYS if k in row}
                rows.append(row)
    return rows
