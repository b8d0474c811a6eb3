"""A shipped policy for evaluation: the recipe it runs on (its own, or the user's, checked to fit its
networks), and its acting nets in a learner built for that recipe."""

from __future__ import annotations

from pathlib import Path

from dct.core.errors import PolicyError, RecipeError
from dct.core.recipe import Recipe, load_recipe, load_recipe_dict, recipe_from_dict
from dct.core.textfile import read_text
from dct.policies.bundle import ShippedPolicy, load_nets
from dct.policies.compat import incompatibilities


def policy_recipe(policy: ShippedPolicy, recipe_file: Path | None = None,
                  overrides: list[str] | None = None) -> tuple[Recipe, str]:
    """(recipe, its text): the policy's own resolved recipe, or `recipe_file`, with overrides; a recipe
    the policy's networks do not fit is a PolicyError naming every field that differs."""
    try:
        own = recipe_from_dict(load_recipe_dict(policy.recipe_path), source=f"policy {policy.name}")
    except RecipeError as exc:  # the policy's own file is damaged: the policy is, not the user's input
        raise PolicyError(f"policy {policy.name}: {exc}") from None
    if recipe_file is None:
        recipe = recipe_from_dict(load_recipe_dict(policy.recipe_path, overrides), source=f"policy {policy.name}")
        text = read_text(policy.recipe_path)
    else:
        recipe, text = load_recipe(recipe_file, overrides), read_text(recipe_file)
    problems = incompatibilities(own, recipe)
    if problems:
        raise PolicyError(f"policy {policy.name} does not fit this recipe (policy vs recipe): {'; '.join(problems)}")
    return recipe, text


def load_shipped_controller(policy, recipe):
    """A shipped policy (dct.policies.bundle.ShippedPolicy) in a learner built for `recipe`, whose fit
    policy_recipe has checked; only its acting nets are loaded."""
    # torch comes with the learner: imported when a policy is loaded, not with its recipe
    from dct.agents.learner import make_learner
    from dct.agents.policy import PolicyController
    from dct.record.checkpoint import error_line

    nets = load_nets(policy)
    learner = make_learner(recipe, len(recipe.eval.profiles))
    modules = learner.acting_modules()
    if set(nets) != set(modules):
        raise PolicyError(f"policy {policy.name} holds nets {sorted(nets)}, {recipe.algo.name} acts with {sorted(modules)}")
    try:
        for name, module in modules.items():
            module.load_state_dict(nets[name])
    except (RuntimeError, KeyError, ValueError, TypeError) as exc:
        raise PolicyError(f"policy {policy.name} does not fit this recipe's networks ({error_line(exc)})") from None
    return PolicyController(learner, int(policy.meta["env_steps"]))
