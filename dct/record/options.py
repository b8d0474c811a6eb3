"""What a run's recorder is told besides its path: the log-time base (the run's start) and the 3D scene."""

from __future__ import annotations

import datetime as dt

from dct.core.recipe import Recipe
from dct.record.scene import ScenePainter


def run_start_ns(run_info: dict) -> int:
    """The run's wall-clock start (run.json `created`, ISO 8601 UTC) in ns since the epoch; 0 if absent."""
    created = run_info.get("created")
    if not created:
        return 0
    return int(dt.datetime.fromisoformat(str(created).replace("Z", "+00:00")).timestamp() * 1000) * 1_000_000


def scene_on(recipe: Recipe, kind: str | None) -> bool:
    """record.scene, or where the recipe leaves it unset: on for eval runs, off for training runs."""
    return recipe.record.scene if recipe.record.scene is not None else kind == "eval"


def scene_painter(recipe: Recipe, envs: list[int] | None = None) -> ScenePainter:
    """The 3D scene of the recipe's platoon, drawing `envs` (None: the recipe's record.scene_envs)."""
    chosen = recipe.record.scene_envs if envs is None else envs
    return ScenePainter(length_m=recipe.platoon.length_m, envs=tuple(dict.fromkeys(int(e) for e in chosen)))


def recorder_options(recipe: Recipe, run_info: dict) -> dict:
    """McapRecorder keyword arguments: log_time = the run's start + simulation time; the scene if
    scene_on (run.json `kind` says eval or train). Every segment of a resumed run shares the base,
    so its clock runs on."""
    scene = scene_painter(recipe) if scene_on(recipe, run_info.get("kind")) else None
    return {"time_base_ns": run_start_ns(run_info), "scene": scene}
