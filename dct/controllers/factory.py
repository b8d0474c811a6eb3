"""The one controller factory: a classical controller from the recipe, or a trained run's policy.

It sits above dct/controllers (numpy), dct/agents (torch) and dct/record (checkpoints). Eval and sweep
cells build every controller through `build_controller`; a shipped policy's controller is
dct.policies.load.load_shipped_controller (the policies layer sits above this one).
"""

from __future__ import annotations

from dct.core.errors import RecipeError
from dct.methods import is_plugin, method


def make_controller(recipe):
    """A non-learning controller for the recipe's algo section: a registry method's, or a plugin's
    (dct/controllers/plugin.py)."""
    if is_plugin(recipe.algo.name):
        from dct.controllers.plugin import make_plugin_controller

        return make_plugin_controller(recipe)
    return classical_controller(recipe.algo, recipe.platoon)


def classical_controller(algo, platoon):
    """The classical controller of an algo section (a recipe's, or a residual policy's base)."""
    m = method(algo.name)
    if m.learns:
        raise RecipeError(f"algo {m.name} learns: train it first, then `dct eval --run ID`")
    return m.build()(algo, platoon)


def build_controller(recipe, source=None, checkpoint: int | None = None):
    """The controller `recipe` evaluates: classical, or the trained policy of the run `source`.

    source: a registry Run (a train run) for learning methods, None for classical ones; checkpoint: the
    env step of the checkpoint to load (default: the last). Learning policies need torch.
    """
    if recipe.is_learning:
        if source is None:
            raise RecipeError(f"algo {recipe.algo.name} learns: train it first, then `dct eval --run ID`")
        return load_policy_controller(source, recipe, checkpoint)
    if checkpoint is not None:
        raise RecipeError("--checkpoint only applies to trained runs")
    return make_controller(recipe)


def load_policy_controller(run, recipe, checkpoint: int | None = None):
    """The policy of a train run (a registry Run) at `checkpoint` (default: the last), for E eval profiles."""
    from dct.agents.learner import make_learner
    from dct.agents.policy import PolicyController
    from dct.record.checkpoint import load_checkpoint, restore_learner

    damage: list[str] = []
    step, ckpt = load_checkpoint(run, checkpoint, damage)
    learner = make_learner(recipe, len(recipe.eval.profiles))
    restore_learner(learner, ckpt, run, step)
    controller = PolicyController(learner, step)
    controller.source_damage = damage  # what the source run's damaged log lost (the CLI says it)
    return controller
