"""Checks of a recipe beyond its schema: profiles exist and are long enough, the platoon fits the road, and
(for a training) the training episodes hold what the training mix places in them."""

from __future__ import annotations

import numpy as np

from dct.core.errors import LeaderProfileError, RecipeError
from dct.core.recipe import Recipe
from dct.data.leaders import LeaderProfile, resolve_profile, training_profiles
from dct.data.splits import eval_window_steps
from dct.platoon.dynamics import START_MARGIN_M, desired_gap_m
from dct.sim.sumo_net import refuse_overfull_background


def platoon_length_m(recipe: Recipe, speed_mps: float) -> float:
    """Front of the leader to the rear of the last follower at the desired gaps for `speed_mps`."""
    p = recipe.platoon
    return p.n_vehicles * p.length_m + (p.n_vehicles - 1) * float(desired_gap_m(speed_mps, p))


def max_travel_m(profile: LeaderProfile, window_steps: int) -> float:
    """The longest distance the leader covers over any window of the profile."""
    csum = np.concatenate([[0.0], np.cumsum(profile.speed_mps)])
    # window from offset o covers speed samples o+1 .. o+window
    sums = csum[window_steps + 1 :] - csum[1 : len(csum) - window_steps]
    return float(sums.max() * profile.dt_s)


def check_recipe(recipe: Recipe) -> list[str]:
    """Raise RecipeError on a recipe that cannot run; return informational notes otherwise."""
    notes: list[str] = []
    dt, window = recipe.platoon.dt_s, recipe.leader.window_steps
    try:
        profiles = [resolve_profile(r, recipe.leader, dt) for r in recipe.eval.profiles]
        pool = training_profiles(recipe.leader, dt, recipe.seed) if recipe.is_learning else []
    except LeaderProfileError as exc:
        raise RecipeError(str(exc)) from None
    for ref, prof in zip(recipe.eval.profiles, profiles, strict=True):
        steps = eval_window_steps(ref, window)  # what evaluation drives (a test-split leader: shorter)
        if prof.max_offset(steps) < recipe.eval.offset_steps:
            raise RecipeError(
                f"eval.profiles: {prof.name} has {prof.steps} samples, eval needs "
                f"{recipe.eval.offset_steps + steps + 1} (offset_steps + window_steps + 1)"
            )
    if recipe.sim.backend == "sumo":
        if recipe.sim.background.in_sumo:
            refuse_overfull_background(recipe.sim.background.per_km)
        needs = [(p, p.travel_m(eval_window_steps(ref, window), recipe.eval.offset_steps))
                 for ref, p in zip(recipe.eval.profiles, profiles, strict=True)]
        needs += [(p, max_travel_m(p, window)) for p in pool]
        for prof, travel in needs:
            need = START_MARGIN_M + platoon_length_m(recipe, float(prof.speed_mps.max())) + travel
            if need > recipe.sim.road_length_m:
                raise RecipeError(
                    f"sim.road_length_m: leader profile {prof.name} needs a road of at least {need:.0f} m "
                    f"(travel {travel:.0f} m + platoon and margin), got {recipe.sim.road_length_m:.0f} m"
                )
        notes.append(f"road {recipe.sim.road_length_m:.0f} m holds every profile's window")
    notes.append(f"{len(profiles)} eval profile(s) x {len(recipe.eval.seeds)} seed(s)")
    return notes


def check_training(recipe: Recipe) -> None:
    """Raise RecipeError on a recipe that evaluates but cannot train: settings only training episodes use.

    Kept apart from the schema and from check_recipe so that an evaluation (a shipped policy's recipe
    with a shorter `leader.window_steps`, say) is never refused for a training mix it does not run."""
    mix, episode_s = recipe.train.blackout, recipe.leader.window_steps * recipe.platoon.dt_s
    # a mix that blacks out no episode has no window to place
    if mix.fraction > 0 and mix.onset_s[1] >= episode_s:
        raise RecipeError(f"train.blackout.onset_s: high ({mix.onset_s[1]} s) is not inside the episode "
                          f"(leader.window_steps x platoon.dt_s = {episode_s:g} s)")
