"""Controllers from outside dct (plugins): found by `algo.name`, built from the recipe, and named honestly.

`algo.name` is either `package.module:Class` (importable from sys.path) or a name a distribution registers
in the `dct.methods` entry-point group:

    [project.entry-points."dct.methods"]
    my-pd = "my_controller.law:PdController"

The class implements the Controller protocol (dct/controllers/base.py): `reset(n_envs, n_vehicles,
env_mask=None)` at the start of every episode batch and `act(obs)` every control step, with `obs` a
dct.platoon.observe.Observation (own state, radar, and the V2V samples each vehicle holds with their ages)
and the return value (commands (E, N-1) in m/s², adjacency (E, N, N) [sender][receiver] of the links the
decision used). It is built as `Class(settings, recipe)`: `settings` is the algo section without `name`,
validated by the class's own pydantic model when the class declares one as `Config` (else a plain dict,
which the constructor checks itself); `recipe` is the whole dct.core.recipe.Recipe (platoon, channel, safety ...).
dct never trains a plugin: a learned one is judged as a frozen policy.
"""

from __future__ import annotations

import importlib
from typing import Any

from pydantic import BaseModel, ValidationError

from dct.core.errors import ControllerError, DctError
from dct.methods import METHODS, plugin_entry_points
from dct.registry.provenance import code_provenance

PROTOCOL = ("reset", "act")  # the methods a plugin class must define


def _one_line(exc: BaseException) -> str:
    """An outside exception as one line: its type and its message with the line breaks folded."""
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def plugin_target(name: str) -> tuple[str, Any]:
    """(module:Class path, the distribution that registers it or None) of an algo name."""
    entry = plugin_entry_points().get(name)
    if entry is not None:
        return entry.value, getattr(entry, "dist", None)
    return name, None


def plugin_class(name: str) -> type:
    """The class an algo name points to, checked against the Controller protocol; ControllerError says
    what is missing (module, attribute, method)."""
    path, _ = plugin_target(name)
    module_name, _, attr = path.partition(":")
    if not attr:
        raise ControllerError(f"algo.name {name!r}: {path!r} is not module:Class")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        where = "" if exc.name == module_name else f" (it imports {exc.name!r}, which is missing)"
        raise ControllerError(f"algo.name {name!r}: no module {module_name!r} can be imported{where}") from None
    except Exception as exc:  # the plugin's own import-time error, shown as its message
        raise ControllerError(f"algo.name {name!r}: importing {module_name} failed: {_one_line(exc)}") from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ControllerError(f"algo.name {name!r}: module {module_name} has no {attr!r}")
        obj = getattr(obj, part)
    if not isinstance(obj, type):
        raise ControllerError(f"algo.name {name!r}: {path} is not a class")
    missing = [m for m in PROTOCOL if not callable(getattr(obj, m, None))]
    if missing:
        raise ControllerError(f"algo.name {name!r}: {path} does not implement the Controller protocol "
                              f"(dct/controllers/base.py): no {' and no '.join(f'{m}()' for m in missing)} method")
    return obj


def plugin_settings(cls: type, name: str, settings: dict) -> Any:
    """The plugin's settings: validated by its `Config` pydantic model when it declares one, else as given."""
    config = getattr(cls, "Config", None)
    if not (isinstance(config, type) and issubclass(config, BaseModel)):
        return dict(settings)
    try:
        return config.model_validate(settings)
    except ValidationError as exc:
        reasons = "; ".join(f"algo.{'.'.join(str(p) for p in e['loc']) or '(section)'}: {' '.join(e['msg'].split())}"
                            for e in exc.errors())
        raise ControllerError(f"algo.name {name!r}: {reasons}") from None


def make_plugin_controller(recipe) -> Any:
    """A recipe's plugin controller, built as `Class(settings, recipe)`; its constructor's error becomes
    a ControllerError with the message shown."""
    name = recipe.algo.name
    cls = plugin_class(name)
    settings = plugin_settings(cls, name, recipe.algo.settings)
    try:
        return cls(settings, recipe)
    except DctError:
        raise
    except Exception as exc:  # any constructor error is the plugin's: one line, with its message
        raise ControllerError(f"algo.name {name!r}: {cls.__module__}:{cls.__qualname__}(settings, recipe) "
                              f"failed: {_one_line(exc)}") from None


def controller_provenance(controller: Any, recipe) -> dict[str, Any]:
    """What evaluated: the method's name and the code behind it (dct.registry.provenance.code_provenance).

    The name is the recipe's algo.name only when `controller` is what the recipe builds (its registry
    class, a trained policy of a learning recipe, its plugin class); any other object is named by its own
    class (module:qualname), so a hand-made controller never passes as the recipe's method."""
    cls = type(controller)
    path = f"{cls.__module__}:{cls.__qualname__}"
    name, algo = recipe.algo.name, recipe.algo.name
    builders = {m.builder: m.name for m in METHODS.values()}
    distribution = None
    if path in builders:
        name = builders[path]
    elif algo in METHODS and METHODS[algo].learns and hasattr(controller, "learner"):
        # a trained policy: named by its method, its code the learner class
        return {"name": algo, "plugin": False, **code_provenance(type(controller.learner))}
    elif algo not in METHODS and plugin_target(algo)[0] == path:
        distribution = plugin_target(algo)[1]
    else:
        name = path  # an object the recipe does not build
    out = code_provenance(cls, distribution)
    return {"name": name, "plugin": name not in METHODS, **out}
