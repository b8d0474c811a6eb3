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
