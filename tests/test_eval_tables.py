"""`dct eval`'s tables: one per split (custom leaders as "custom: FILE"), yardstick rows from the registry,
and runs labelled by their method wherever a user sees them."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
import yaml

from dct.core.recipe import load_recipe, recipe_from_dict, recipe_to_yaml
from tests.helpers import run_cli
from tests.test_plugins import EXAMPLE_SRC, IMPORT_PATH, recipe_dict, write_recipe

ROOT = Path(__file__).resolve().parents[1]
WIDE = {"COLUMNS": "200"}  # at invoke time only: the console outlives a test (set before its import, it would stay)
TRAIN_CSV = ROOT / "dct" / "data" / "ngsim" / "i80_0400_veh2139.csv"


@pytest.fixture
def example_on_path(monkeypatch):
    """The example plugin package importable (its src folder on sys.path)."""
    monkeypatch.syspath_prepend(str(EXAMPLE_SRC))


def eval_runs(runs_dir: Path) -> list[dict]:
    return [json.loads((p / "run.json").read_text()) for p in sorted(runs_dir.iterdir()) if p.is_dir()]


def metrics_of(runs_dir: Path, run_id: str) -> dict:
    return json.loads((runs_dir / run_id / "metrics.json").read_text())


def mean_s_all(metrics: dict, split: str) -> float:
    means = metrics["splits"][split]["metrics"]["string_stability"]["mean"]
    return sum(means) / len(means)


def quickstart_setting(tmp_path: Path, algo: dict) -> Path:
    """A one-episode recipe (100 steps, one leader, one seed) in the quickstart's setting that runs `algo`."""
    from dct.core.recipe import load_recipe_dict

    data = load_recipe_dict(ROOT / "recipes" / "quickstart.yaml")
    data.update(name="plugin-test", algo=algo, eval={"profiles": ["i80_0400_veh2139"], "seeds": [0], "splits": []})
    data["leader"].update(profiles=["i80_0400_veh2139"], window_steps=100)  # the episodes: no part of the setting
    path = tmp_path / "plugin.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_plugins_eval_shows_tuned_path_and_lqr_on_the_same_episodes_cached_on_the_second_call(
        runs_dir, tmp_path, example_on_path, monkeypatch):  # fmt: skip
    monkeypatch.setenv("DCT_YARDSTICK", "1")
    recipe = quickstart_setting(tmp_path, {"name": IMPORT_PATH, "kp": 0.25})
    first = run_cli("eval", str(recipe), env=WIDE)
    assert first.exit_code == 0, first.output
    runs = eval_runs(runs_dir)
    yard = [r for r in runs if "yardstick_key" in r["tags"]]
    assert sorted(r["method"] for r in yard) == ["lqr-cacc", "path-cacc"]
    (mine,) = [r for r in runs if r["method"] == IMPORT_PATH]
    # the rows: the plugin by its class name, then the yardsticks, in the split table and the headline
    for text in ("PdController", "PATH CACC: quickstart-path-cacc-tuned", "LQR-CACC (default weights)",
                 "train profiles: 1 episode(s)"):
        assert text in first.output, text
    # the same episodes: the eval's (profile, seed) pairs, and the yardsticks' figures are their runs'
    episodes = lambda rid: [(e["profile"], e["seed"]) for e in metrics_of(runs_dir, rid)["per_episode"]]  # noqa: E731
    assert all(episodes(r["id"]) == episodes(mine["id"]) for r in yard)
    for r in yard:
        assert f"{mean_s_all(metrics_of(runs_dir, r['id']), 'train'):.4f}" in first.output
    # tuned PATH runs with the gains the shipped quickstart tuning found, in the quickstart's setting
    resolved = yaml.safe_load((runs_dir / next(r["id"] for r in yard if r["method"] == "path-cacc")
                               / "resolved.yaml").read_text())  # fmt: skip
    assert resolved["algo"]["c1"] == load_recipe(ROOT / "recipes" / "tuned" / "quickstart-path-cacc.yaml").algo.c1

    second = run_cli("eval", str(recipe), env=WIDE)
    assert second.exit_code == 0, second.output
    assert len(eval_runs(runs_dir)) == len(runs) + 1  # only the plugin ran again: the yardsticks came cached
    for r in yard:
        assert f"{mean_s_all(metrics_of(runs_dir, r['id']), 'train'):.4f}" in second.output

    quiet = run_cli("eval", str(recipe), "--no-yardstick", env=WIDE)
    assert quiet.exit_code == 0 and "LQR-CACC" not in quiet.output and "PdController" in quiet.output


def test_a_setting_nobody_tuned_gets_a_row_that_says_so_and_no_gains_from_elsewhere(runs_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("DCT_YARDSTICK", "1")
    recipe = write_recipe(tmp_path, {"name": "acc"})  # the abstract channel at its defaults: no shipped tuning
    res = run_cli("eval", str(recipe), env=WIDE)
    assert res.exit_code == 0, res.output
    assert "PATH CACC: no tuned gains for this setting" in res.output and "LQR-CACC (default weights)" in res.output
    yard = [r for r in eval_runs(runs_dir) if "yardstick_key" in r["tags"]]
    assert [r["method"] for r in yard] == ["lqr-cacc"]  # nothing ran for the row without gains
    line = next(ln for ln in res.output.splitlines() if "no tuned gains for this setting" in ln)
    assert not re.search(r"\d\.\d{4}", line)  # dashes, not figures


def test_the_gap_to_the_bound_shows_once_the_bound_is_in_the_registry(runs_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("DCT_YARDSTICK", "1")
    recipe = write_recipe(tmp_path, {"name": "acc"})
    before = run_cli("eval", str(recipe), env=WIDE).output
    assert "gap to bound" not in before and "once `dct yardsticks` or `dct oracle` has computed it" in before
    from dct.loops.oracle import run_oracles
    from dct.methods import BOUND

    run_oracles(load_recipe(recipe), runs_dir, which=(BOUND,))
    res = run_cli("eval", str(recipe), env=WIDE)
    assert res.exit_code == 0 and "gap to bound" in res.output and "has computed it" not in res.output
    assert res.output.count(" %") >= 3  # the run's row and both yardsticks' carry a gap


@pytest.fixture
def source_run(runs_dir):
    """A registry run whose recipe evaluates its profile and the test split (only its resolved.yaml is read)."""
    from dct.registry import create_run, ensure_root

    data = recipe_dict({"name": "acc"})
    data["eval"]["splits"] = ["test"]
    text = recipe_to_yaml(recipe_from_dict(data))
    ensure_root(runs_dir)
    return create_run(runs_dir, "with-test", 0, "eval", text, text)


def test_custom_leaders_get_their_own_table_and_never_the_test_split(runs_dir, tmp_path, source_run, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copy(TRAIN_CSV, tmp_path / "my.csv")  # a copy under its own name: no bundled split claims it
    res = run_cli("eval", "--run", source_run.id, "--set", "eval.profiles=[my.csv]", "--runs-dir", runs_dir, env=WIDE)
    assert res.exit_code == 0, res.output
    assert "custom: my.csv: 1 episode(s)" in res.output
    assert "train profiles" not in res.output and "test split" not in res.output
    (new,) = [r for r in eval_runs(runs_dir) if r["id"] != source_run.id]
    metrics = metrics_of(runs_dir, new["id"])
    assert set(metrics["splits"]) == {"custom"} and metrics["episodes"] == 1


def test_an_eval_profiles_override_drops_the_recipes_splits_unless_they_are_set_too():
    from dct.cli.eval_cmd import own_eval_set

    assert own_eval_set(["eval.profiles=[my.csv]"]) == ["eval.profiles=[my.csv]", "eval.splits=[]"]
    assert own_eval_set(["eval.profiles=[a.csv]", "eval.splits=[test]"]) == ["eval.profiles=[a.csv]",
                                                                             "eval.splits=[test]"]  # fmt: skip
    assert own_eval_set(["eval.seeds=[1]"]) == ["eval.seeds=[1]"] and own_eval_set(None) is None


# --------------------------------------------------------------------------- labels
def test_a_method_is_labelled_by_registry_label_entry_point_or_class_name():
    from dct.analysis.run_names import method_label, method_title

    assert method_label("dct-marl") == "DCT-MARL"
    assert method_label("my-pd") == "my-pd"
    assert method_label("my_controller.law:PdController") == "PdController"
    assert method_title("dct-marl", {"seed": 0, "train_steps": 100_000, "channel": "abstract"}) == \
        "DCT-MARL, seed 0, 100k steps, abstract"
    assert method_title("path-cacc", {"seed": 3, "train_steps": 100_000, "channel": "cv2x"}) == "PATH CACC, cv2x"


def test_runs_are_listed_by_method_with_the_recipe_in_its_own_column(runs_dir, tmp_path, example_on_path):
    assert run_cli("eval", write_recipe(tmp_path, {"name": IMPORT_PATH}), "-q").exit_code == 0
    (row,) = json.loads(run_cli("runs", "--json").output)
    assert row["settings"] == {"channel": "abstract", "train_steps": 1_000_000, "seed": 0}
    table = run_cli("runs", env=WIDE).output
    header = next(line for line in table.splitlines() if "method" in line)
    assert "recipe" in header
    line = next(line for line in table.splitlines() if row["id"] in line)
    assert "PdController, abstract" in line and "plugin-test" in line.split(row["id"])[1]


def test_runs_of_one_method_are_told_apart_by_their_salient_fields_first():
    from dct.analysis.compare import group_methods

    base = {"name": "quick", "channel": {"model": "abstract"}, "train": {"total_steps": 100_000}, "algo": {"x": 1}}
    other = {"name": "paper", "channel": {"model": "cv2x"}, "train": {"total_steps": 1_000_000}, "algo": {"x": 2}}
    labels = [label for label, _ in group_methods([("DCT-MARL", base, 0), ("DCT-MARL", other, 1)])]
    assert labels == ["DCT-MARL (100k steps, abstract, recipe quick)", "DCT-MARL (1M steps, cv2x, recipe paper)"]


def test_legend_titles_are_unique():
    from types import SimpleNamespace

    from dct.analysis import run_names

    def fake(rid, recipe):
        return SimpleNamespace(id=rid, info={"recipe": recipe})

    runs = [fake("x-aaaaaa", "a"), fake("x-bbbbbb", "b"), fake("x-cccccc", "b"), fake("x-dddddd", "c")]
    titles = {"x-dddddd": "LQR-CACC, cv2x"}
    original = run_names.run_title
    try:
        run_names.run_title = lambda r: titles.get(r.id, "PATH CACC, cv2x")
        assert run_names.unique_titles(runs) == ["PATH CACC, cv2x (a)", "PATH CACC, cv2x (b)·bbbbbb",
                                                 "PATH CACC, cv2x (b)·cccccc", "LQR-CACC, cv2x"]  # fmt: skip
    finally:
        run_names.run_title = original
