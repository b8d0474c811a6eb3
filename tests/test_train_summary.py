"""dct train's end of training: the summary panel beside the references, the warm-up label, the
checkpoint evals' S_i in TensorBoard live and exported."""

import re
from pathlib import Path

import pytest

from dct.core.recipe import load_recipe, recipe_to_yaml
from dct.loops import yardsticks
from dct.loops.train import progress_info
from dct.loops.train_summary import references, set_summaries, summary_episodes
from dct.loops.yardsticks import NO_TUNED, tuned_recipe
from dct.methods import BESIDE_RESULT
from tests.helpers import run_cli
from tests.test_train import TINY

TUNED = next(m for m, variant in BESIDE_RESULT if variant == "tuned")
DEFAULT = next(m for m, variant in BESIDE_RESULT if variant == "default")


def _tuned_copy(recipe, folder, name, **sections):
    """A `dct tune`-like result: the recipe with the tuned method's algo section (and `sections` changed)."""
    data = recipe.model_dump(mode="json")
    data.update(name=name, algo={"name": TUNED, "c1": 0.2}, **sections)
    data["platoon"]["radar"] = True  # the controller's own: not part of the setting
    path = folder / f"{name}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    from dct.core.recipe import recipe_from_dict

    path.write_text(recipe_to_yaml(recipe_from_dict(data, source=name)))
    return path


def test_the_progress_note_names_the_warm_up_while_it_lasts():
    assert progress_info(True, []) == "warm-up"
    assert progress_info(True, [-2.0, -4.0]).startswith("warm-up · return") and "-3.0" in progress_info(True, [-2.0, -4.0])
    assert progress_info(False, [-2.0]) == f"return {-2.0:8.1f}"  # learning: no warm-up label left behind
    assert progress_info(False, []) == "learning"


def test_the_tuned_reference_is_the_tuned_recipe_of_the_same_setting(tmp_path):
    recipe = load_recipe("recipes/quickstart.yaml", [s for s in TINY if s != "--set"])
    other = _tuned_copy(recipe, tmp_path / "a", "other-channel", channel={"model": "ideal"})
    # the env count and the leaders are no part of the setting (the leaders are the episodes)
    same = _tuned_copy(recipe, tmp_path / "b", "same-setting", sim={**recipe.sim.model_dump(mode="json"), "envs": 1},
                       leader={**recipe.leader.model_dump(mode="json"), "window_steps": 300})  # fmt: skip
    assert tuned_recipe(recipe, TUNED, (tmp_path / "a",)) is None  # another channel is another setting
    path, own = tuned_recipe(recipe, TUNED, (tmp_path / "a", tmp_path / "b"))
    assert path == same and own.name == "same-setting" and path != other
    assert tuned_recipe(recipe, DEFAULT, (tmp_path / "b",)) is None  # the method must match too
    headway = load_recipe("recipes/quickstart.yaml", ["platoon.headway_s=0.5"])
    assert tuned_recipe(headway, TUNED, (tmp_path / "b",)) is None  # another platoon is another setting


def test_the_shipped_tunings_are_package_data_and_found_for_their_own_settings():
    """The quickstart's and the paper's recipes find their tuned PATH CACC in dct/data/tuned (no recipes/
    checkout needed); a regime of its own has none; recipes/ links to the very same files."""
    import fnmatch
    import tomllib

    (folder,) = yardsticks.TUNED_DIRS
    assert folder.parent.name == "data" and folder.parent.parent.name == "dct"
    patterns = tomllib.loads(Path("pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["dct.data"]
    files = [f"tuned/{f.name}" for f in folder.iterdir()]
    assert files and all(any(fnmatch.fnmatch(f, pat) for pat in patterns) for f in files), files  # in the wheel
    for recipe, tuned in (("recipes/quickstart.yaml", "quickstart-path-cacc.yaml"),
                          ("recipes/quickstart-dct.yaml", "quickstart-path-cacc.yaml"),
                          ("recipes/paper-dct.yaml", "paper-path-cacc.yaml"),
                          ("recipes/paper/lqr-cacc.yaml", "paper-path-cacc.yaml")):  # fmt: skip
        path, own = tuned_recipe(load_recipe(recipe), TUNED)
        assert path == folder / tuned and own.algo.name == TUNED, recipe
    assert tuned_recipe(load_recipe("recipes/regimes/burst-2s.yaml"), TUNED) is None
    for link, target in (("recipes/tuned/quickstart-path-cacc.yaml", "quickstart-path-cacc.yaml"),
                         ("recipes/paper/tuned/path-cacc.yaml", "paper-path-cacc.yaml")):  # fmt: skip
        assert Path(link).is_symlink() and Path(link).resolve() == (folder / target).resolve(), link


def test_a_sumo_recipe_leaves_uncached_references_unevaluated(tmp_path):
    recipe = load_recipe("recipes/quickstart.yaml", ["sim.backend=sumo", f"sim.sumo.fcd_path={tmp_path / 'fcd.xml'}",
                                                     "eval.splits=[]"])  # fmt: skip
    base = summary_episodes(recipe)
    assert base.sim.sumo.fcd_path is None and recipe.sim.sumo.fcd_path  # no evaluation overwrites the training's FCD
    assert base.eval.splits == ["test"] and base.eval.profiles == recipe.eval.profiles  # the test split joins
    refs = references(base, tmp_path / "runs")
    by_method = {r.method: r for r in refs}
    assert set(by_method) == {TUNED, DEFAULT}
    # the quickstart's gains were tuned on the numpy twin: none stand in for SUMO's
    assert by_method[TUNED].contender is None and by_method[TUNED].why_missing == NO_TUNED
    assert by_method[DEFAULT].run is None and "not cached" in by_method[DEFAULT].why_missing


def _panel_number(output: str, row_start: str) -> tuple[str, str]:
    line = next(ln for ln in output.splitlines() if ln.strip("│ ").startswith(row_start))
    train, test = re.findall(r"\d+\.\d{4}", line)
    return train, test


@pytest.mark.slow
def test_the_summary_panel_sets_the_final_checkpoint_beside_the_references(tmp_path, monkeypatch, one_torch_thread):
    """A tiny training ends with the panel: the final checkpoint's S_i (a checkpoint eval run, read back) beside
    the tuned PATH CACC of the setting and lqr-cacc on the same episodes, throughput and paths; the S_i also
    reach the run's live TensorBoard events, and `dct export --tensorboard` writes the same."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from dct.registry import list_runs

    runs = tmp_path / "runs"
    recipe = load_recipe("recipes/quickstart.yaml", [s for s in TINY if s != "--set"])
    tuned = _tuned_copy(recipe, tmp_path / "recipes", "tiny-path-tuned")
    monkeypatch.setattr(yardsticks, "TUNED_DIRS", (tmp_path / "recipes",))
    monkeypatch.setenv("COLUMNS", "200")
    res = run_cli("train", "recipes/quickstart.yaml", *TINY, "--max-steps", "200", "--tensorboard", "--runs-dir", runs)
    assert res.exit_code == 0, res.output
    out = res.output
    train_run = next(i for i in list_runs(runs, kind="train"))
    evals = {i["recipe"]: i for i in list_runs(runs, kind="eval")}
    assert set(evals) == {"quickstart", "tiny-path-tuned", f"quickstart-{DEFAULT}"}  # one eval run each
    final = evals["quickstart"]
    assert final["parent"] == train_run["id"] and final["checkpoint"] == 200
    from dct.registry import find_run

    for name, row in (("quickstart", "DCT-MARL"), ("tiny-path-tuned", "PATH CACC"), (f"quickstart-{DEFAULT}", "LQR-CACC")):
        sets = set_summaries(find_run(runs, evals[name]["id"]))
        assert _panel_number(out, row) == (f"{sets['train']['mean_s_i']:.4f}", f"{sets['test']['mean_s_i']:.4f}")
    assert "checkpoint 200" in out and "tuned: tiny-path-tuned" in out and tuned.exists()
    assert re.search(r"0 → 200 env steps in [\d.]+ s, [\d,]+ env steps/s", out)
    for path in (runs / train_run["id"], runs / train_run["id"] / "log.mcap", runs / train_run["id"] / "tensorboard"):
        assert str(path) in out
    # the references now come from the yardsticks cache
    assert all(r.cached for r in references(summary_episodes(recipe), runs))

    # the final checkpoint's S_i, live below the run's TensorBoard events and exported alike
    run_dir = runs / train_run["id"]
    sets = set_summaries(find_run(runs, final["id"]))
    live = EventAccumulator(str(run_dir / "tensorboard" / "checkpoint_evals"))
    live.Reload()
    assert [(e.step, e.value) for e in live.Scalars("checkpoint_eval/s_i_test")] == [
        (200, pytest.approx(sets["test"]["mean_s_i"], rel=1e-6))]
    assert live.Scalars("checkpoint_eval/s_i_from_cav2_train")[0].value == pytest.approx(
        sets["train"]["mean_s_i_from_cav2"], rel=1e-6)
    res = run_cli("export", train_run["id"], "--tensorboard", tmp_path / "tb", "--runs-dir", runs)
    assert res.exit_code == 0, res.output
    exported = EventAccumulator(str(tmp_path / "tb" / train_run["id"] / "checkpoint_evals"))
    exported.Reload()
    assert sorted(exported.Tags()["scalars"]) == sorted(live.Tags()["scalars"])
    for tag in live.Tags()["scalars"]:
        assert [(e.step, e.value) for e in exported.Scalars(tag)] == [(e.step, e.value) for e in live.Scalars(tag)]


def test_quiet_prints_no_panel_and_evaluates_nothing_and_no_eval_keeps_times_and_paths(tmp_path, one_torch_thread):
    from dct.registry import list_runs

    runs = tmp_path / "runs"
    res = run_cli("train", "recipes/quickstart.yaml", *TINY, "--max-steps", "100", "-q", "--runs-dir", runs)
    assert res.exit_code == 0 and "env steps/s" not in res.output and "S_i" not in res.output
    assert list_runs(runs, kind="eval") == []
    res = run_cli("train", "recipes/quickstart.yaml", *TINY, "--max-steps", "100", "--no-eval", "--runs-dir", runs)
    assert res.exit_code == 0 and "not evaluated (--no-eval)" in res.output and "env steps/s" in res.output
    assert list_runs(runs, kind="eval") == []


def test_the_fill_hint_names_the_episodes_of_the_summary(tmp_path, monkeypatch):
    """The `dct yardsticks` call the panel prints for missing references caches them under the keys the
    summary looks them up by: same episodes (the test split joined, no FCD file), same tuned recipe."""
    import shlex
    from types import SimpleNamespace

    from dct.cli.train_summary import _fill_hint
    from dct.loops.yardsticks import cache_key, contenders

    recipe = load_recipe("recipes/quickstart.yaml", ["sim.backend=sumo", f"sim.sumo.fcd_path={tmp_path / 'f.xml'}",
                                                     "eval.splits=[]"])  # fmt: skip
    (tmp_path / "resolved.yaml").write_text(recipe_to_yaml(recipe))
    tuned = _tuned_copy(recipe, tmp_path / "recipes", "sumo-path-tuned")
    base = summary_episodes(recipe)
    monkeypatch.setattr(yardsticks, "TUNED_DIRS", (tmp_path / "recipes",))
    refs = references(base, tmp_path / "runs")
    assert all(r.contender is not None and r.run is None for r in refs)
    hint = _fill_hint(SimpleNamespace(dir=tmp_path), recipe, base, ["--with", str(tuned)], tmp_path / "runs")
    args = shlex.split(hint.split(": ", 1)[1])
    assert args[:3] == ["dct", "yardsticks", str(tmp_path / "resolved.yaml")]
    assert args[args.index("--runs-dir") + 1] == str(tmp_path / "runs")  # the registry the summary reads
    overrides = [args[i + 1] for i, a in enumerate(args) if a == "--set"]
    with_files = [args[i + 1] for i, a in enumerate(args) if a == "--with"]
    items = contenders(load_recipe(args[2], overrides), [__import__("pathlib").Path(f) for f in with_files], [])
    assert {cache_key(r.contender) for r in refs} <= {cache_key(c) for c in items}
