"""Helpers shared by tests: recipes built in code and a constant-speed leader."""

from __future__ import annotations

import numpy as np

from dct.leaders import LeaderProfile
from dct.recipe import recipe_from_dict


def make_recipe(**sections):
    data = {"name": "t", "algo": {"name": "path-cacc"}}
    data.update(sections)
    return recipe_from_dict(data)


def constant_leader(speed_mps: float = 10.0, steps: int = 700, dt_s: float = 0.1) -> LeaderProfile:
    return LeaderProfile("const", np.full(steps, speed_mps), np.zeros(steps), dt_s)


def make_arrays(n_envs: int = 2, n_vehicles: int = 3, seed: int = 0, step: int = 0):
    """Random StepArrays of one vector-env step, with every null the writer must handle (leader
    fields, nothing held, no SINR on the diagonal)."""
    from dct.step_arrays import StepArrays

    rng = np.random.default_rng(seed)
    shape, links = (n_envs, n_vehicles), (n_envs, n_vehicles, n_vehicles)

    def follower_only(a: np.ndarray) -> np.ndarray:
        a[:, 0] = np.nan  # the leader has no predecessor
        return a

    delay_ms = rng.uniform(0, 300, links)
    delay_ms[rng.random(links) < 0.3] = np.nan  # nothing held from that sender
    sinr_db = rng.normal(10, 5, links)
    sinr_db[:, np.arange(n_vehicles), np.arange(n_vehicles)] = np.nan  # no link to itself
    return StepArrays(
        episode=np.full(n_envs, 3),
        step=np.full(n_envs, step),
        t_s=np.full(n_envs, step * 0.1),
        position_m=rng.uniform(0, 500, shape),
        speed_mps=rng.uniform(0, 30, shape),
        accel_mps2=rng.uniform(-3, 3, shape),
        command_mps2=rng.uniform(-3, 3, shape),
        gap_m=follower_only(rng.uniform(2, 40, shape)),
        spacing_error_m=follower_only(rng.normal(0, 2, shape)),
        speed_error_mps=follower_only(rng.normal(0, 1, shape)),
        reward=follower_only(-rng.random(shape)),
        collided=rng.random(n_envs) < 0.5,
        delay_ms=delay_ms,
        dropped=rng.random(links) < 0.2,
        adjacency=(rng.random(links) < 0.4).astype(np.int64),
        sinr_db=sinr_db,
    )
