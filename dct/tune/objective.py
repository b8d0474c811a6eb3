"""A tuning trial's evaluation: a controller over fixed episodes drawn from the recipe's TRAINING distribution.

The episodes are the training pool's profiles (never `eval.profiles` or a test split), each window at a
random offset when the recipe trains that way, over the recipe's own channel; they are drawn once from
the study seed, so every trial of a study drives exactly the same episodes (common random numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dct.analysis.metrics import rms_jerk, string_stability
from dct.core import seeding
from dct.core.recipe import Recipe, recipe_from_dict
from dct.data.leaders import training_profiles
from dct.loops.env import EpisodeSpec
from dct.loops.evaluate import drive_batch


def tuning_batches(
    recipe: Recipe, episodes_per_profile: int, study_seed: int
) -> list[tuple[int, list[EpisodeSpec]]]:
    """(env seed, one spec per training profile) for each of `episodes_per_profile` batches."""
    pool = training_profiles(recipe.leader, recipe.platoon.dt_s, recipe.seed)
    window = recipe.leader.window_steps
    rng = seeding.rng(study_seed, "tune-episodes")
    batches = []
    for k in range(episodes_per_profile):
        specs = []
        for prof in pool:
            high = prof.max_offset(window)
            offset = int(rng.integers(high + 1)) if recipe.leader.random_offset and high > 0 else 0
            specs.append(EpisodeSpec(profile=prof, offset=offset, seed=k))
        batches.append((seeding.stream_seed(study_seed, "tune", k), specs))
    return batches


def drive(recipe: Recipe, controller, env_seed: int, specs: list[EpisodeSpec]) -> list:
    """Every episode of one batch, run to its end (window or collision): its EpisodeTrace. A diverged
    trial is not an error here: its non-finite S_i makes it infeasible (score_traces)."""
    return drive_batch(recipe, controller, env_seed, specs, check_finite=False)


@dataclass(frozen=True)
class TrialScore:
    """What a study needs of one evaluation: objective, the two constraints' inputs, and per-CAV detail."""

    mean_s: float  # mean over CAVs of the mean over episodes of S_i (the objective)
    s_per_cav: list[float]
    rms_jerk_per_cav_mps3: list[float]  # mean over episodes
    collisions: int  # collision onsets over every episode and CAV
    collided_episodes: int
    episodes: int

    @property
    def max_rms_jerk_mps3(self) -> float:
        return max(self.rms_jerk_per_cav_mps3) if self.rms_jerk_per_cav_mps3 else math.nan


def score_traces(traces: list, dt_s: float) -> TrialScore:
    """Objective and constraint inputs of a set of episodes (NaN-free means; a diverged value stays inf)."""
    s = np.stack([string_stability(tr.spacing_error_m, tr.speed_mps) for tr in traces])
    jerk = np.stack([rms_jerk(tr.accel_mps2, dt_s) for tr in traces])
    hits = [int(np.sum(tr.collided)) for tr in traces]
    s_cav, jerk_cav = np.nanmean(s, axis=0), np.nanmean(jerk, axis=0)
    return TrialScore(
        mean_s=float(np.mean(s_cav)),
        s_per_cav=[float(v) for v in s_cav],
        rms_jerk_per_cav_mps3=[float(v) for v in jerk_cav],
        collisions=int(sum(hits)),
        collided_episodes=int(sum(h > 0 for h in hits)),
        episodes=len(traces),
    )


def evaluate_trial(resolved: dict, episodes_per_profile: int, study_seed: int) -> dict:
    """Worker entry point (top level, so a spawned process can run it): score a resolved recipe dict."""
    from dct.controllers.factory import make_controller

    recipe = recipe_from_dict(resolved, source="tuning trial")
    controller = make_controller(recipe)
    traces = []
    for env_seed, specs in tuning_batches(recipe, episodes_per_profile, study_seed):
        traces += drive(recipe, controller, env_seed, specs)
    score = score_traces(traces, recipe.platoon.dt_s)
    return {**score.__dict__, "max_rms_jerk_mps3": score.max_rms_jerk_mps3}
