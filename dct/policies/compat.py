"""Whether a policy fits a recipe: the fields that shape its networks' inputs and outputs must agree."""

from __future__ import annotations

from dct.core.recipe import Recipe

# beyond the whole `algo` section (the method and its networks): agent count, observation features and
# their scales, the action range
INTERFACE_FIELDS = (
    "platoon.n_vehicles",
    "platoon.radar",
    "platoon.accel_min_mps2",
    "platoon.accel_max_mps2",
    "channel.max_age_ms",
)


def _get(data: dict, path: str):
    for key in path.split("."):
        data = data.get(key) if isinstance(data, dict) else None
    return data


def incompatibilities(policy_recipe: Recipe, recipe: Recipe) -> list[str]:
    """'field: policy value vs recipe value' for every interface field where the two recipes differ."""
    mine, theirs = policy_recipe.model_dump(mode="json"), recipe.model_dump(mode="json")
    if mine["algo"]["name"] != theirs["algo"]["name"]:
        fields = ["algo.name"]  # another method: its other algo fields say nothing more
    else:
        fields = [f"algo.{k}" for k in sorted(set(mine["algo"]) | set(theirs["algo"]))]
    fields += list(INTERFACE_FIELDS)
    return [f"{f}: {_get(mine, f)!r} vs {_get(theirs, f)!r}" for f in fields if _get(mine, f) != _get(theirs, f)]
