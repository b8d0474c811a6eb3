"""Per-regime gains in a sweep: an algo_files entry mapping regime names (and `default`) to recipe files,
validated like the rest, kept in sweep.json, and the report saying where each row's gains were tuned."""

from __future__ import annotations

import json
from pathlib import Path

import orjson
import pytest

from dct.core.errors import RecipeError
from dct.core.recipe import load_recipe_dict, recipe_from_dict
from dct.sweep import cell_recipes, create_sweep, expand_cells, load_sweep_file, open_sweep, run_sweep
from tests.helpers import refused

REPO = Path(__file__).resolve().parents[1]
TINY = {"sim": {"backend": "numpy", "envs": 1}, "leader": {"window_steps": 40},
        "eval": {"profiles": ["i80_0400_veh2139"], "seeds": [0]},
        "channel": {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 0.4},
                                                      "delay": {"kind": "constant", "ms": 200}}}}  # fmt: skip


def _recipe(name: str, headway_s: float, algo: dict) -> str:
    return json.dumps({**TINY, "name": name, "algo": algo, "platoon": {"headway_s": headway_s}})


def _folder(tmp_path: Path, gains: str) -> Path:
    """Two regimes (short: h 0.6 s, long: h 1.0 s), an ACC file tuned on short (its recipe is short's, algo
    aside, as `dct tune` writes it) and one tuned elsewhere (h 1.4 s, named like a tuned paper file)."""
    (tmp_path / "short.yaml").write_text(_recipe("regime-short", 0.6, {"name": "path-cacc"}))
    (tmp_path / "long.yaml").write_text(_recipe("regime-long", 1.0, {"name": "path-cacc"}))
    (tmp_path / "short-acc.yaml").write_text(_recipe("regime-short-acc-tuned", 0.6, {"name": "acc", "kp": 0.41, "kv": 1.3}))
    (tmp_path / "paper-acc.yaml").write_text(_recipe("paper-acc-tuned", 1.4, {"name": "acc", "kp": 0.12, "kv": 0.7}))
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nbase: long.yaml\nregimes: {{short: short.yaml, long: long.yaml}}\n"
                     f"algo_files:\n  acc-tuned: {gains}\n"
                     "axes:\n  regime: [short, long]\n  algo: [acc-tuned, acc]\n")  # fmt: skip
    return sweep


PER_REGIME = "{short: short-acc.yaml, default: paper-acc.yaml}"


def test_a_per_regime_entry_gives_each_regime_its_file_and_the_rest_the_default(tmp_path):
    spec, base, _ = load_sweep_file(_folder(tmp_path, PER_REGIME))
    got = {c.key: recipe_from_dict(cell_recipes(spec, base, c)[0]) for c in expand_cells(spec)}
    short, long = got["regime=short,algo=acc-tuned"], got["regime=long,algo=acc-tuned"]
    assert (short.algo.kp, short.algo.kv) == (0.41, 1.3) and short.platoon.headway_s == 0.6
    assert (long.algo.kp, long.algo.kv) == (0.12, 0.7) and long.platoon.headway_s == 1.0
    assert short.name == "s-short-acc-tuned" and spec.algo_variant("acc-tuned") == "tuned"
    assert got["regime=long,algo=acc"].algo.kp == recipe_from_dict({"name": "x", "algo": {"name": "acc"}}).algo.kp
    # where the gains come from: tuned on short itself, in the paper setting for long
    assert spec.algo_origin("acc-tuned", "short") == {"file": "short-acc.yaml", "recipe": "regime-short-acc-tuned",
                                                      "tuned": True, "setting": "regime-short", "here": True}  # fmt: skip
    assert spec.algo_origin("acc-tuned", "long") == {"file": "paper-acc.yaml", "recipe": "paper-acc-tuned",
                                                     "tuned": True, "setting": "paper", "here": False}  # fmt: skip
    assert spec.algo_origin("acc", "long") is None


def test_one_file_for_every_regime_is_tuned_here_only_where_its_setting_is_the_regimes(tmp_path):
    spec, _, _ = load_sweep_file(_folder(tmp_path, "short-acc.yaml"))
    assert spec.algo_origin("acc-tuned", "short")["here"] and not spec.algo_origin("acc-tuned", "long")["here"]


def test_sweep_json_keeps_each_regimes_section(tmp_path):
    sweep = _folder(tmp_path, PER_REGIME)
    state = create_sweep(sweep, tmp_path / "runs")
    (tmp_path / "short-acc.yaml").write_text(_recipe("regime-short-acc-tuned", 0.6, {"name": "acc", "kp": 0.9}))
    again = open_sweep(tmp_path / "runs", state.id)
    assert again.recipes("regime=short,algo=acc-tuned")[0]["algo"] == {"name": "acc", "kp": 0.41, "kv": 1.3}
    assert again.recipes("regime=long,algo=acc-tuned")[0]["algo"] == {"name": "acc", "kp": 0.12, "kv": 0.7}
    assert again.spec.algo_origin("acc-tuned", "short")["here"]


@pytest.mark.parametrize(("gains", "extra", "needle"), [
    ("{shrot: short-acc.yaml, default: paper-acc.yaml}", "", "algo_files: acc-tuned: shrot not in regimes (short, long)"),
    ("{short: short-acc.yaml}", "", "no file for regime long (name it, or give default: FILE)"),
    ("{short: short-acc.yaml, default: missing.yaml}", "", "acc-tuned.default: recipe file not found"),
    ("{short: short-acc.yaml, default: {name: dwoc}}", "", "acc-tuned.default names a 'dwoc' algo section"),
    ("{short: {kp: 0.3}, default: paper-acc.yaml}", "", "acc-tuned.short: neither a recipe file nor an algo section"),
    ("{}", "", "an empty mapping"),
    ("paper-acc.yaml", "algo_origins: {}\n", "algo_origins is written by dct sweep"),
])  # fmt: skip
def test_bad_per_regime_entries_are_one_line_errors(tmp_path, gains, extra, needle):
    sweep = _folder(tmp_path, gains)
    sweep.write_text(sweep.read_text() + extra)
    with pytest.raises(RecipeError, match="algo_files|algo_origins") as err:
        load_sweep_file(sweep)
    assert needle in str(err.value)


def test_an_unknown_regime_is_refused_by_dct_sweep_with_exit_2_and_nothing_written(tmp_path):
    sweep = _folder(tmp_path, "{shrot: short-acc.yaml, default: paper-acc.yaml}")
    refused("sweep", sweep, "--runs-dir", tmp_path / "runs", match="shrot not in regimes")
    assert not (tmp_path / "runs").exists()


def test_a_per_regime_entry_needs_a_regime_axis_and_default_is_no_regime_name(tmp_path):
    (tmp_path / "a.yaml").write_text(_recipe("a", 1.0, {"name": "acc"}))
    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: s\nbase: a.yaml\nalgo_files: {acc-tuned: {default: a.yaml}}\naxes: {algo: [acc-tuned]}\n")
    with pytest.raises(RecipeError, match="no regime axis"):
        load_sweep_file(sweep)
    sweep.write_text("name: s\nbase: a.yaml\nregimes: {default: a.yaml}\naxes: {regime: [default]}\n")
    with pytest.raises(RecipeError, match="'default' is reserved"):
        load_sweep_file(sweep)


def test_the_regimes_sweep_runs_path_retuned_where_it_was_and_says_so():
    spec, base, _ = load_sweep_file(REPO / "recipes" / "sweeps" / "regimes.yaml")
    tuned = {p.stem for p in (REPO / "recipes" / "regimes" / "tuned").glob("*.yaml")}
    assert len(tuned) == 4
    quickstart = load_recipe_dict(REPO / "recipes" / "tuned" / "quickstart-path-cacc.yaml")["algo"]
    for cell in expand_cells(spec):
        regime = cell.values["regime"]
        if cell.values["algo"] != "path-cacc-tuned" or cell.values["seed"] != 0:
            continue
        algo = cell_recipes(spec, base, cell)[0]["algo"]
        origin = spec.algo_origin("path-cacc-tuned", regime)
        if regime in tuned:
            assert algo == load_recipe_dict(REPO / "recipes" / "regimes" / "tuned" / f"{regime}.yaml")["algo"], regime
            assert origin["here"], regime  # the tuned file's recipe is the regime's
        else:
            assert algo == quickstart and origin["setting"] == "quickstart" and not origin["here"], regime
    assert spec.algo_origin("dcacc-tuned", "headway-0.3")["setting"] == "paper"
    # Ploeg and DWOC retuned on the same four regimes, their paper-tuned gains elsewhere
    for key, method in (("ploeg-cacc-tuned", "ploeg-cacc"), ("dwoc-tuned", "dwoc")):
        assert {p.stem for p in (REPO / "recipes" / "regimes" / "tuned" / method).glob("*.yaml")} == tuned, method
        for regime in spec.axes["regime"]:
            origin = spec.algo_origin(key, regime)
            assert origin["tuned"] and origin["here"] == (regime in tuned), (key, regime)
            assert regime in tuned or origin["setting"] == "paper", (key, regime)
    # the yardsticks retuned on the four regimes where the radio weighs most, their default weights elsewhere
    for key, method in (("lqr-cacc-tuned", "lqr-cacc"), ("dmpc-cacc-tuned", "dmpc-cacc")):
        here = {p.stem for p in (REPO / "recipes" / "regimes" / "tuned" / method).glob("*.yaml")}
        assert here == tuned, method
        for regime in spec.axes["regime"]:
            origin = spec.algo_origin(key, regime)
            if regime in here:
                assert origin["tuned"] and origin["here"], (key, regime)
            else:
                assert origin["file"] is None and not origin["tuned"], (key, regime)


@pytest.mark.slow  # runs the tiny sweep's cells (spawned processes)
def test_the_regime_report_says_where_each_rows_gains_were_tuned(tmp_path):
    from dct.report import write_report

    runs_dir, out = tmp_path / "runs", tmp_path / "page"
    state = run_sweep(create_sweep(_folder(tmp_path, PER_REGIME), runs_dir), runs_dir, jobs=1)
    write_report([state.id], runs_dir, out, command=f"dct report {state.id} --out page")
    rows = {(r["regime"], r["algo"]): r for r in orjson.loads((out / "records.json").read_bytes())["rows"]}
    assert rows[("short", "acc-tuned")]["label"] == "ACC, tuned on this regime"
    assert rows[("long", "acc-tuned")]["label"] == "ACC, paper-tuned gains"
    assert rows[("short", "acc-tuned")]["method"] == rows[("long", "acc-tuned")]["method"] == "acc"
    assert rows[("short", "acc")]["label"] == "ACC" and rows[("short", "acc")]["gains"] is None
    page = (out / "README.md").read_text()
    matrix = page.split("## All-CAV mean S_i", 1)[1].split("\n## ", 1)[0]
    line = next(x for x in matrix.splitlines() if x.startswith("| ACC, tuned on this regime (‡: paper-tuned gains)"))
    short, long = line.strip("|").split("|")[1:3]
    assert "‡" not in short and "‡" in long  # the long regime's cell ran gains tuned elsewhere
    assert "**ACC, paper-tuned gains**" in page or "| ACC, paper-tuned gains |" in page


def test_an_inline_default_beside_tuned_files_is_labelled_untuned_gains(tmp_path):
    """`default: {name: acc}` (the method at its defaults) beside a file tuned on one regime: the tuned
    regime's row says "tuned on this regime", the default's "untuned gains", and the matrix row marks it ‡."""
    from dataclasses import replace
    from types import SimpleNamespace

    from dct.report.regimes import TUNED_HERE, UNTUNED, RegimeReport, RegimeRow, _gains, _labels, row_label

    spec, _, _ = load_sweep_file(_folder(tmp_path, "{short: short-acc.yaml, default: {name: acc}}"))
    assert spec.algo_origin("acc-tuned", "long") == {"file": None, "recipe": None, "tuned": False,
                                                     "setting": None, "here": False}  # fmt: skip
    assert spec.algo_origin("acc-tuned", "short")["here"]
    state = SimpleNamespace(spec=spec)
    gains = {r: _gains(state, "acc-tuned", r) for r in ("short", "long")}
    assert gains == {"short": TUNED_HERE, "long": UNTUNED}
    assert _gains(state, "acc", "long") is None  # the method itself: no algo_files entry, no claim
    labels = {r: row_label("acc", spec.algo_variant("acc-tuned"), g) for r, g in gains.items()}
    assert labels == {"short": "ACC, tuned on this regime", "long": "ACC, untuned gains"}
    rows = {(r, "acc-tuned"): RegimeRow(regime=r, algo="acc-tuned", label=labels[r], method="acc", kind="classical",
                                        planned_seeds=1, planned_episodes=1, split="train", record=None,
                                        pending=None, gains=g) for r, g in gains.items()}  # fmt: skip
    report = RegimeReport(sweeps=["s"], regimes=["short", "long"], algos=["acc-tuned"], rows=rows,
                          split="train")
    assert _labels(report) == {"acc-tuned": "ACC, tuned on this regime (‡: untuned gains)"}
    # a sweep that predates algo_origins says nothing of its cells' gains: the legend does not call them untuned
    rows[("long", "acc-tuned")] = replace(rows[("long", "acc-tuned")], gains=None)
    assert _labels(replace(report, rows=rows)) == {
        "acc-tuned": "ACC, tuned on this regime (‡: gains from another setting)"
    }
