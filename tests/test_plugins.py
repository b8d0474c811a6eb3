"""Bring your own controller: plugins by import path and entry point, their provenance, and bad plugins."""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import yaml

from dct.core.recipe import recipe_from_dict
from tests.helpers import refused, registry_is_whole, run_cli

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_SRC = ROOT / "examples" / "my_controller" / "src"
LAW = EXAMPLE_SRC / "my_controller" / "law.py"
IMPORT_PATH = "my_controller.law:PdController"
ENTRY_NAME = "my-pd"
PYPROJECT = tomllib.loads((EXAMPLE_SRC.parent / "pyproject.toml").read_text())


def recipe_dict(algo: dict) -> dict:
    """A one-episode recipe (100 steps, one leader, one seed) that runs `algo`."""
    return {
        "name": "plugin-test",
        "leader": {"source": "ngsim", "profiles": ["i80_0400_veh2139"], "window_steps": 100},
        "sim": {"backend": "numpy"},
        "channel": {"model": "abstract", "max_age_ms": 500},
        "algo": algo,
        "eval": {"profiles": ["i80_0400_veh2139"], "seeds": [0]},
    }


def write_recipe(tmp_path: Path, algo: dict) -> Path:
    path = tmp_path / "plugin.yaml"
    path.write_text(yaml.safe_dump(recipe_dict(algo)))
    return path


@pytest.fixture
def example_on_path(monkeypatch):
    """The example package importable as if installed (its src folder on sys.path)."""
    monkeypatch.syspath_prepend(str(EXAMPLE_SRC))


@pytest.fixture
def example_installed(tmp_path, monkeypatch, example_on_path):
    """The example package as an editable install looks to importlib.metadata: a dist-info folder on
    sys.path with its entry point and a direct_url.json that says editable."""
    project = PYPROJECT["project"]
    site = tmp_path / "site"
    info = site / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    entries = "".join(f"{k} = {v}\n" for k, v in project["entry-points"]["dct.methods"].items())
    (info / "entry_points.txt").write_text(f"[dct.methods]\n{entries}")
    (info / "top_level.txt").write_text("my_controller\n")
    (info / "direct_url.json").write_text(json.dumps({"url": EXAMPLE_SRC.parent.as_uri(),
                                                      "dir_info": {"editable": True}}))
    monkeypatch.syspath_prepend(str(site))


def only_run(runs_dir: Path) -> dict:
    (folder,) = [p for p in runs_dir.iterdir() if p.is_dir()]
    return json.loads((folder / "run.json").read_text())


def found_by_method(name: str) -> list[str]:
    res = run_cli("runs", "--json", "--method", name)
    assert res.exit_code == 0, res.output
    return [r["id"] for r in json.loads(res.output)]


def test_a_plugin_by_import_path_runs_under_dct_eval(runs_dir, tmp_path, example_on_path):
    res = run_cli("eval", write_recipe(tmp_path, {"name": IMPORT_PATH, "kp": 0.25}), "-q")
    assert res.exit_code == 0, res.output
    info = only_run(runs_dir)
    method = info["code"]
    assert info["method"] == IMPORT_PATH  # the name dct runs and compare show
    assert method["name"] == IMPORT_PATH and method["import_path"] == IMPORT_PATH and method["plugin"] is True
    assert method["source_sha256"] == hashlib.sha256(LAW.read_bytes()).hexdigest()
    assert method["distribution"] is None  # on sys.path, not installed: no version to claim
    metrics = json.loads((runs_dir / info["id"] / "metrics.json").read_text())
    assert metrics["episodes"] == 1
    assert found_by_method(IMPORT_PATH) == [info["id"]]
    refused("runs", "--method", ENTRY_NAME, match=ENTRY_NAME)  # not installed here: a name nothing has


def test_a_plugin_by_entry_point_records_its_distribution(runs_dir, tmp_path, example_installed):
    res = run_cli("eval", write_recipe(tmp_path, {"name": ENTRY_NAME}), "-q")
    assert res.exit_code == 0, res.output
    info = only_run(runs_dir)
    method = info["code"]
    assert info["method"] == ENTRY_NAME
    assert method["name"] == ENTRY_NAME and method["import_path"] == IMPORT_PATH
    assert (method["distribution"], method["version"], method["editable"]) == ("my-controller", "0.1.0", True)
    assert method["source_sha256"] == hashlib.sha256(LAW.read_bytes()).hexdigest()
    # found by its name and by its import path; a registry method's filter does not match it
    assert found_by_method(ENTRY_NAME) == found_by_method(IMPORT_PATH) == [info["id"]]
    from dct.methods import CLASSICAL_ALGOS

    assert found_by_method(CLASSICAL_ALGOS[0]) == []


def test_plugin_settings_are_validated_by_its_config_model(runs_dir, tmp_path, example_on_path):
    refused("eval", write_recipe(tmp_path, {"name": IMPORT_PATH, "kp": -1}), match="algo.kp: Input should be greater than 0")
    refused("eval", write_recipe(tmp_path, {"name": IMPORT_PATH, "gain": 1}), match="algo.gain: Extra inputs")
    assert not runs_dir.exists() or not any(runs_dir.iterdir())


def test_evaluate_with_a_custom_controller_records_that_controller(runs_dir, example_on_path):
    from my_controller.law import PdConfig, PdController

    from dct.loops.evaluate import evaluate
    from dct.methods import METHODS

    recipe = recipe_from_dict(recipe_dict({"name": next(n for n, m in METHODS.items() if m.builder.endswith(
        ":PathCacc"))}))
    run = evaluate(recipe, runs_dir, PdController(PdConfig(), recipe), log=False)
    method = json.loads((run.dir / "run.json").read_text())["code"]
    assert method["name"] == IMPORT_PATH != recipe.algo.name
    assert method["import_path"] == IMPORT_PATH
    # the recipe's own controller is named by the recipe's method, its code the registry's class
    from dct.controllers.factory import make_controller

    run = evaluate(recipe, runs_dir, make_controller(recipe), log=False)
    method = json.loads((run.dir / "run.json").read_text())["code"]
    assert (method["name"], method["import_path"]) == (recipe.algo.name, METHODS[recipe.algo.name].builder)
    assert method["distribution"] == "dct" and method["plugin"] is False


BAD_PLUGINS = '''
import numpy as np


class NoAct:
    def __init__(self, settings, recipe):
        pass

    def reset(self, n_envs, n_vehicles, env_mask=None):
        pass


class Neither:
    pass


class Boom:
    def __init__(self, settings, recipe):
        raise ValueError("gain must be positive,\\n got " + str(settings.get("gain")))

    def reset(self, n_envs, n_vehicles, env_mask=None):
        pass

    def act(self, obs):
        pass


class NanAt3:
    def __init__(self, settings, recipe):
        self.calls = 0

    def reset(self, n_envs, n_vehicles, env_mask=None):
        self.calls = 0

    def act(self, obs):
        e, n = obs.position_m.shape
        command = np.zeros((e, n - 1))
        if self.calls == 3:
            command[0, 1] = np.nan
        self.calls += 1
        return command, np.zeros((e, n, n))


class RaisesAt2(NanAt3):
    def act(self, obs):
        if self.calls == 2:
            raise KeyError("lost my gains")
        return super().act(obs)


class WrongShape(NanAt3):
    def act(self, obs):
        e, n = obs.position_m.shape
        return np.zeros((e, n)), np.zeros((e, n, n))
'''


@pytest.fixture
def bad_plugins(tmp_path, monkeypatch, example_on_path):
    folder = tmp_path / "plugins"
    folder.mkdir()
    (folder / "bad_plugins.py").write_text(BAD_PLUGINS)
    monkeypatch.syspath_prepend(str(folder))


@pytest.mark.parametrize(("algo", "match"), [
    ({"name": "no_such_module_here:Cls"}, "no module 'no_such_module_here' can be imported"),
    ({"name": "my_controller.law:Missing"}, "module my_controller.law has no 'Missing'"),
    ({"name": "bad_plugins:NoAct"}, "does not implement the Controller protocol (dct/controllers/base.py): no act() method"),
    ({"name": "bad_plugins:Neither"}, "no reset() and no act() method"),
    ({"name": "bad_plugins:Boom", "gain": -2}, "failed: ValueError: gain must be positive, got -2"),
    ({"name": "bad_plugins:NanAt3"}, "the controller's command is nan at env 0 episode 0 step 3: vehicle 2"),
    ({"name": "bad_plugins:RaisesAt2"}, "act() failed at episode 0 step 2: KeyError: 'lost my gains' (seed 0)"),
    ({"name": "bad_plugins:WrongShape"}, "returned commands of shape (1, 6), expected (1, 5)"),
    ({"name": "not-a-plugin"}, "'not-a-plugin' is not a method"),
])  # fmt: skip
def test_a_bad_plugin_is_one_line_exit_2_and_writes_nothing(runs_dir, tmp_path, bad_plugins, algo, match):
    refused("eval", write_recipe(tmp_path, algo), "-q", match=match)
    registry_is_whole(runs_dir)
    assert not runs_dir.exists() or not [p for p in runs_dir.iterdir() if p.is_dir()]


def test_the_example_law_closes_the_gap(example_on_path):
    """The example is a working controller: a follower behind its spacing target accelerates, ahead of it brakes."""
    from my_controller.law import PdConfig, PdController

    from dct.loops.env import VecPlatoonEnv

    recipe = recipe_from_dict(recipe_dict({"name": IMPORT_PATH}))
    controller = PdController(PdConfig(ka=0.0), recipe)
    env = VecPlatoonEnv(recipe, n_envs=1, seed=0)
    try:
        from dct.loops.evaluate import eval_batches

        obs = env.reset(eval_batches(recipe)[0].specs)
    finally:
        env.close()
    controller.reset(1, obs.n_vehicles)
    target = recipe.platoon.standstill_m + recipe.platoon.headway_s * obs.speed_mps[:, 1:]
    command, adjacency = controller.act(obs)
    expected = 0.2 * (obs.radar_gap_m[:, 1:] - target) + 0.7 * obs.radar_rel_speed_mps[:, 1:]
    np.testing.assert_allclose(command, expected)
    assert adjacency.shape == (1, obs.n_vehicles, obs.n_vehicles)


def test_runs_without_a_method_record_are_found_by_their_recipes_algo(tmp_path):
    """A train run's run.json has no `method`: --method falls back to its resolved recipe's algo.name."""
    from dct.methods import LEARNING_ALGOS
    from dct.registry import create_run, list_runs

    runs = tmp_path / "runs"
    runs.mkdir()
    text = yaml.safe_dump({"name": "r", "algo": {"name": LEARNING_ALGOS[0]}})
    run = create_run(runs, "r", 0, "train", text, text)
    assert [r["id"] for r in list_runs(runs, method=LEARNING_ALGOS[0])] == [run.id]
    assert list_runs(runs, method=LEARNING_ALGOS[1]) == []


def test_the_example_package_registers_its_class_under_its_entry_point():
    """The fake install above mirrors the package: its pyproject names the class the tests run."""
    assert PYPROJECT["project"]["entry-points"]["dct.methods"] == {ENTRY_NAME: IMPORT_PATH}


def test_dct_methods_lists_installed_plugins(example_installed):
    res = run_cli("methods", "--json")
    rows = [json.loads(line) for line in res.output.splitlines()]
    assert {"name": ENTRY_NAME, "label": IMPORT_PATH, "kind": "plugin"}.items() <= rows[-1].items()
    from dct.methods import METHODS

    assert [r["name"] for r in rows[:-1]] == list(METHODS)
