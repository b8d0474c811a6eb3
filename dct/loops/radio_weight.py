"""The radio weight of a regime: how much its channel costs the recipe's controller, against a perfect one.

    weight = S(recipe's controller, recipe's channel) / S(same controller, channel.model ideal)

S is the all-CAV mean string stability: the mean over CAVs of each CAV's mean S_i over the episodes
(the tuning objective's statistic), over the test split's leaders x eval.seeds in dct eval's windows.
Both sides drive exactly the same episodes: chunks of CHUNK_EPISODES leaders, each chunk with the same
env seed on both sides (chunk_seed), so the same leader windows, initial gaps and actuator lags; only the
channel differs, its impairment layer switched off on the perfect side. A weight near 1 says the radio
does not matter in this regime; the regime suite wants >= 1.25.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from dct.analysis.metrics import collisions, string_stability
from dct.core import seeding
from dct.core.errors import RecipeError
from dct.core.recipe import Recipe, recipe_from_dict

PERFECT_CHANNEL = {"model": "ideal", "impair": {}}  # the reference: every packet arrives at once
WEIGHT_TARGET = 1.25  # a regime where the radio matters (issue 32)


@dataclass(frozen=True)
class ChannelScore:
    """One side of the weight: the controller's string stability over the episodes on one channel."""

    mean_s: float  # all-CAV mean S_i
    s_per_cav: list[float]
    collisions: int  # collision onsets over every episode and CAV
    episodes: int
    per_episode: dict[str, list[float]]  # "<profile>@<eval seed>" -> S_i per CAV


@dataclass(frozen=True)
class RadioWeight:
    recipe: str
    algo: str
    regime: ChannelScore
    perfect: ChannelScore
    profiles: list[str]
    seeds: list[int]

    @property
    def weight(self) -> float:
        if self.perfect.mean_s <= 0 or not math.isfinite(self.perfect.mean_s):
            return math.nan
        return self.regime.mean_s / self.perfect.mean_s

    def as_dict(self) -> dict:
        return {**asdict(self), "weight": self.weight}


def weight_recipes(recipe: Recipe, profiles: list[str] | None = None) -> tuple[Recipe, Recipe]:
    """(regime, perfect-channel) recipes evaluating the test split (eval.splits [test]), or just `profiles`
    (a subset, for a quick check) when given; everything else is the recipe's."""
    evaluation = recipe.eval.model_copy(update={"profiles": list(profiles), "splits": []} if profiles
                                        else {"profiles": [], "splits": ["test"]})  # fmt: skip
    regime = recipe.model_copy(update={"eval": evaluation})
    data = regime.model_dump(mode="json")
    data["channel"] = {**data["channel"], **PERFECT_CHANNEL}
    return regime, recipe_from_dict(data, source=f"{recipe.name} (perfect channel)")


CHUNK_EPISODES = 6  # episodes side by side in one env: vectorised, yet a chunk reproduces on its own


def chunk_seed(root_seed: int, profiles: list[str], eval_seed: int) -> int:
    """The env seed of one chunk of weight episodes: a stream of its own per (member profiles, eval seed), so
    a chunk's draws (channel, initial gaps, lags) do not depend on the other chunks weighed beside it."""
    return seeding.stream_seed(root_seed, "radio-weight:" + ",".join(profiles), eval_seed)


def channel_score(recipe: Recipe) -> ChannelScore:
    """The recipe's controller over every eval episode of the recipe (numpy or SUMO, as it says), in chunks
    of CHUNK_EPISODES consecutive profiles, each chunk in its own seeded env (chunk_seed): weighing one
    chunk's profiles alone reproduces their share of the whole exactly."""
    from dct.controllers.factory import make_controller
    from dct.loops.evaluate import drive_batch, eval_batches

    if recipe.is_learning:
        raise RecipeError(f"{recipe.name}: the radio weight is measured with a classical controller "
                          f"(algo {recipe.algo.name} learns)")  # fmt: skip
    controller = make_controller(recipe)
    per_episode: dict[str, list[float]] = {}
    hits = 0
    for batch in eval_batches(recipe):
        batch_recipe = recipe
        if batch.window_steps != recipe.leader.window_steps:
            leader = recipe.leader.model_copy(update={"window_steps": batch.window_steps})
            batch_recipe = recipe.model_copy(update={"leader": leader})
        for start in range(0, len(batch.specs), CHUNK_EPISODES):
            specs = batch.specs[start:start + CHUNK_EPISODES]
            seed = chunk_seed(recipe.seed, [sp.profile.name for sp in specs], batch.seed)
            for spec, trace in zip(specs, drive_batch(batch_recipe, controller, seed, specs, check_finite=False),
                                   strict=True):  # fmt: skip
                per_episode[f"{spec.profile.name}@{batch.seed}"] = [
                    float(v) for v in string_stability(trace.spacing_error_m, trace.speed_mps)]
                hits += int(collisions(trace.gap_m).sum())
    s_cav = np.nanmean(np.array(list(per_episode.values()), dtype=np.float64), axis=0)
    return ChannelScore(float(np.mean(s_cav)), [float(v) for v in s_cav], hits, len(per_episode), per_episode)


def mean_s_of(per_episode: dict[str, list[float]]) -> float:
    """The all-CAV mean S_i of recorded per-episode values (ChannelScore.per_episode)."""
    return float(np.mean(np.nanmean(np.array(list(per_episode.values()), dtype=np.float64), axis=0)))


def radio_weight(recipe: Recipe, profiles: list[str] | None = None) -> RadioWeight:
    """The regime's radio weight for its own (classical) controller; see the module docstring."""
    regime, perfect = weight_recipes(recipe, profiles)
    refs = list(profiles) if profiles else None
    if refs is None:
        from dct.data.splits import eval_refs

        refs = eval_refs([], ["test"])
    return RadioWeight(recipe.name, recipe.algo.name, channel_score(regime), channel_score(perfect), refs,
                       list(recipe.eval.seeds))  # fmt: skip


def recipe_header(text: str) -> str:
    """The comment paragraph a recipe file opens with (what the regime stresses), '#' marks removed."""
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        if not line.startswith(WEIGHT_LINE):
            lines.append(line[1:].strip())
    return " ".join(lines).strip()


WEIGHT_LINE = "# Radio weight:"


def weight_line(w: RadioWeight) -> str:
    """The header line a regime recipe records its measured weight in."""
    return (f"{WEIGHT_LINE} {w.weight:.3f} = S {w.regime.mean_s:.4f} / {w.perfect.mean_s:.4f} (perfect channel), "
            f"all-CAV mean S_i, {w.regime.episodes} test-split episodes, with this file's {w.algo} gains "
            f"(`dct regimes weigh`; docs/results/regimes/)")  # fmt: skip


def record_weight(text: str, w: RadioWeight) -> str:
    """The recipe text with its header's weight line replaced (or added at the end of the header)."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith(WEIGHT_LINE):
            lines[i] = weight_line(w)
            break
        if not line.startswith("#"):
            lines.insert(i, weight_line(w))
            break
    return "\n".join(lines) + "\n"


def weights_page(rows: list[tuple[str, str, RadioWeight]], command: str) -> str:
    """docs/results/regimes/README.md: one row per regime (file name, its header, its weight)."""
    hit = [name for name, _, w in rows if w.weight >= WEIGHT_TARGET and not name.startswith("tuned/")]
    n_regimes = sum(not name.startswith("tuned/") for name, _, _ in rows)
    tuned = [name.removeprefix("tuned/") for name, _, _ in rows if name.startswith("tuned/")]
    kept = [name for name in tuned
            if next(w for n, _, w in rows if n == f"tuned/{name}").weight >= WEIGHT_TARGET]  # fmt: skip
    out = [
        "# Regimes where the radio matters: the radio weight of each",
        "",
        "The radio weight of a regime is S(PATH CACC, the regime's channel) / S(PATH CACC, a perfect channel),",
        "S the all-CAV mean string stability S_i over the 42 test-split leaders (eval.splits [test], seed 0),",
        "both sides driving the same episodes (same leader windows, env seeds and actuator lags; only the",
        "channel differs). PATH CACC runs with the gains `dct tune` found for the quickstart",
        "(recipes/tuned/quickstart-path-cacc.yaml), not gains retuned per regime; a `tuned/<regime>` row is",
        "that regime with PATH CACC retuned on it by `dct tune`, which may lean less on the radio. The episodes",
        f"run in chunks of {CHUNK_EPISODES} test leaders, each chunk seeded by its members, so any chunk reproduces alone",
        "(tests/test_regimes.py re-derives one). Each weight rests on one channel draw per episode",
        "(eval.seeds [0]); other draws of the same episodes move it by several per cent (headway-0.3 reads",
        "2.0 to 2.2 across draws), so read a weight to about 10 %. Regenerated by",
        "",
        f"    {command}",
        "",
        f"{len(hit)} of {n_regimes} regimes reach a weight of at least {WEIGHT_TARGET}: "
        f"{', '.join(hit) or 'none'}. The others are kept as negative results: the stressor alone does "
        "not make the radio matter for this controller."
        + (f" Retuned on its regime, PATH CACC keeps a weight of at least {WEIGHT_TARGET} in "
           f"{len(kept)} of {len(tuned)} regimes: {', '.join(kept) or 'none'} (details at the end)." if tuned else ""),
        "",
        "| regime | weight | S regime | S perfect | collisions (regime / perfect) | episodes |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, _, w in rows:
        out.append(f"| {name} | {w.weight:.3f} | {w.regime.mean_s:.4f} | {w.perfect.mean_s:.4f} | "
                   f"{w.regime.collisions} / {w.perfect.collisions} | {w.regime.episodes} |")  # fmt: skip
    out += ["", "## What each regime stresses", ""]
    for name, header, w in rows:
        out += [f"**{name}** (`recipes/regimes/{name}.yaml`, weight {w.weight:.3f}): {header}", ""]
    by_name = {name: w for name, _, w in rows}
    for name, w in by_name.items():
        base = by_name.get(name.removeprefix("tuned/")) if name.startswith("tuned/") else None
        if base is not None:
            out += [f"Retuned on {base.recipe.removeprefix('regime-')} (`{name}`), PATH CACC's S is "
                    f"{w.regime.mean_s:.4f} on the regime's channel and {w.perfect.mean_s:.4f} on a perfect one "
                    f"(quickstart gains: {base.regime.mean_s:.4f} and {base.perfect.mean_s:.4f}): the weight goes from "
                    f"{base.weight:.3f} to {w.weight:.3f}"
                    f"{', still above' if w.weight >= WEIGHT_TARGET else ', below'} the {WEIGHT_TARGET} mark"
                    f"{'' if w.weight >= WEIGHT_TARGET else ' once retuned'}.", ""]
    return "\n".join(out).rstrip() + "\n"


def weights_json(weights: dict[str, RadioWeight]) -> str:
    """The weights as JSON, one line per list (an episode's S_i per CAV stays on one line of the diff)."""
    import json

    def dump(value, depth: int) -> str:
        pad = "  " * (depth + 1)
        if isinstance(value, dict) and value:
            items = [f"{pad}{json.dumps(k)}: {dump(v, depth + 1)}" for k, v in value.items()]
            return "{\n" + ",\n".join(items) + "\n" + "  " * depth + "}"
        return json.dumps(value)

    return dump({name: w.as_dict() for name, w in weights.items()}, 0) + "\n"
