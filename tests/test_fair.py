"""The fair comparison: the classical sweep is exactly the tuned and default recipes in the learners'
setting; the summary table's numbers are the per-run metrics reduced per seed, then across seeds; the
win / tie / lose sentences follow CI separation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dct.analysis.summary import SCALARS, summary_cells, summary_data, verdict_lines, verdicts
from dct.core.errors import RecipeError
from dct.core.recipe import load_recipe_dict, recipe_from_dict
from dct.sweep import cell_recipes, create_sweep, expand_cells, load_sweep_file, open_sweep

REPO = Path(__file__).resolve().parents[1]
SWEEPS = REPO / "recipes" / "sweeps"
CLASSICAL = ("acc", "path-cacc", "ploeg-cacc", "dwoc")


# --------------------------------------------------------------------------- the classical sweep
def test_classical_sweep_cells_are_the_tuned_and_default_recipes_in_the_learners_setting():
    spec, base, _ = load_sweep_file(SWEEPS / "classical.yaml")
    learners, learner_base, _ = load_sweep_file(SWEEPS / "paper-300k.yaml")
    assert spec.base == learners.base and base == learner_base  # the learners' setting, not the tuned files'
    cells = expand_cells(spec)
    assert len(cells) == 3 * 2 * len(CLASSICAL)
    seen = set()
    for cell in cells:
        value, seed = cell.values["algo"], cell.values["seed"]
        method, variant = value.rsplit("-", 1)
        assert spec.algo_variant(value) == variant and variant in ("tuned", "default")
        source = REPO / "recipes" / "paper" / ("tuned" if variant == "tuned" else "") / f"{method}.yaml"
        train, evaluation = cell_recipes(spec, base, cell)
        got = recipe_from_dict(train)
        want = recipe_from_dict(load_recipe_dict(source))
        assert got.algo == want.algo, cell.key  # exactly the file's gains
        assert got.name == f"classical-{method}-{variant}" and got.seed == seed
        # every other section is the learners' base (the tuned files only differ from it in algo and name)
        mine = got.model_dump(exclude={"algo", "name", "seed"})
        assert mine == recipe_from_dict(learner_base).model_dump(exclude={"algo", "name", "seed"})
        assert mine == want.model_dump(exclude={"algo", "name", "seed"})
        assert evaluation == train
        seen.add((method, variant))
    assert seen == {(m, v) for m in CLASSICAL for v in ("tuned", "default")}
    tuned = recipe_from_dict(cell_recipes(spec, base, next(c for c in cells if c.values["algo"] == "path-cacc-tuned"))[0])
    assert tuned.algo.c1 != recipe_from_dict(load_recipe_dict(REPO / "recipes/paper/path-cacc.yaml")).algo.c1


def test_sweep_json_keeps_the_algo_section_that_ran(tmp_path):
    """The section is read when the sweep is created: editing the file later changes nothing on resume."""
    recipe = tmp_path / "t.yaml"
    recipe.write_text("name: t\nalgo: {name: acc, kp: 0.7, kv: 0.9}\n")
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nbase: {REPO / 'recipes/paper/acc.yaml'}\nalgo_files: {{acc-mine: t.yaml}}\n"
                     "axes: {algo: [acc, acc-mine]}\nset: {sim.backend: numpy}\n")  # fmt: skip
    state = create_sweep(sweep, tmp_path / "runs")
    recipe.write_text("name: t\nalgo: {name: acc, kp: 0.1, kv: 0.1}\n")
    again = open_sweep(tmp_path / "runs", state.id)
    train, _ = again.recipes("algo=acc-mine")
    assert train["algo"] == {"name": "acc", "kp": 0.7, "kv": 0.9} and train["name"] == "s-acc-mine"
    assert again.recipes("algo=acc")[0]["algo"] == {"name": "acc"} and again.spec.algo_variant("acc") is None


@pytest.mark.parametrize(
    ("files", "needle"),
    [
        ("{tuned: t.yaml}", "is not <algo name>-<variant>"),
        ("{dwoc-tuned: t.yaml}", "names a 'acc' algo section"),
        ("{acc-tuned: missing.yaml}", "recipe file not found"),
    ],
)
def test_bad_algo_files_are_refused(tmp_path, files, needle):
    (tmp_path / "t.yaml").write_text("name: t\nalgo: {name: acc, kp: 0.7}\n")
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nbase: {REPO / 'recipes/paper/acc.yaml'}\nalgo_files: {files}\naxes: {{seed: [0]}}\n")
    with pytest.raises(RecipeError, match=needle):
        load_sweep_file(sweep)


# --------------------------------------------------------------------------- summary numbers by hand
def _episode(profile: str, s: list[float], jerk: list[float], gap: list[float], collisions: list[float],
             split: str = "train") -> dict:  # fmt: skip
    return {"profile": profile, "split": split, "metrics": {
        "string_stability": s, "rms_jerk_mps3": jerk, "min_gap_m": gap, "min_ttc_s": [None] * len(s),
        "collisions": collisions}}  # fmt: skip


def _run(offset: float, n_profiles: int = 3, scale: float = 1.0) -> dict:
    """A run_metrics-shaped record: per profile one train and one test episode, values set by offset."""
    eps = []
    for p in range(n_profiles):
        base = offset + 0.01 * p
        eps.append(_episode(f"p{p}", [scale * (base + c) for c in (0.5, 0.1, 0.2, 0.3)], [1 + base, 2 + base, 0.5],
                            [5 + p, 4.0, 6.0], [0, 0, 0]))  # fmt: skip
        eps.append(_episode(f"t{p}", [scale * (2 * base + c) for c in (0.5, 0.1, 0.2, 0.3)], [1.0, 3 + base, 0.5],
                            [3.0, 2 + p, 6.0], [0, 1 if offset > 0.5 else 0, 0], split="test"))  # fmt: skip
    return {"cavs": ["CAV1", "CAV2", "CAV3", "CAV4"], "per_episode": eps}


def _split(rm: dict, split: str) -> dict:
    return {**rm, "per_episode": [ep for ep in rm["per_episode"] if ep["split"] == split]}


def test_summary_cells_are_per_seed_means_then_the_mean_over_seeds():
    runs = [(seed, _run(0.1 * seed)) for seed in range(3)]
    per_split = {"train": [("A", [(s, _split(rm, "train")) for s, rm in runs])],
                 "test": [("A", [(s, _split(rm, "test")) for s, rm in runs])]}  # fmt: skip
    data = summary_data(per_split, reps=200)
    train, test = data["rows"]
    assert (train["split"], test["split"]) == ("train", "test")
    assert train["size"]["n_seeds"] == 3 and train["size"]["episodes_per_seed"] == [3, 3, 3]
    by_hand = {
        "s_all": lambda ep: np.mean(ep["metrics"]["string_stability"]),  # every CAV: the headline
        "s_mean": lambda ep: np.mean(ep["metrics"]["string_stability"][1:]),  # CAV2.. only
        "jerk_max": lambda ep: max(ep["metrics"]["rms_jerk_mps3"]),
        "min_gap": lambda ep: min(ep["metrics"]["min_gap_m"]),
        "collisions": lambda ep: sum(ep["metrics"]["collisions"]),
    }
    for row, split in ((train, "train"), (test, "test")):
        for name, fn in by_hand.items():
            seeds = [np.mean([fn(ep) for ep in rm["per_episode"] if ep["split"] == split]) for _, rm in runs]
            est = row["mean"][name]
            assert est["value"] == pytest.approx(np.mean(seeds)), (split, name)
            assert min(seeds) - 1e-12 <= est["lo"] <= est["value"] <= est["hi"] <= max(seeds) + 1e-12
        assert row["iqm"]["s_all"]["value"] == pytest.approx(row["mean"]["s_all"]["value"])  # symmetric values: IQM = mean
    assert [m["key"] for m in data["scalars"]][:3] == ["s_all", "s_all.iqm", "s_mean"]  # the headline first
    assert "gap" not in {m["key"] for m in data["scalars"]}  # no bound row: no gap column
    assert "min_ttc" not in {m["name"] for m in data["scalars"]}  # no episode has a TTC: left out
    assert "cut_pct" not in {m["name"] for m in data["scalars"]}
    assert test["collisions"] == 0 and train["collided_episodes"] == 0


def _methods(spec: dict[str, tuple[float, float]]) -> dict:
    """summary_data of methods whose S_i are offset (centre) ± spread over three seeds, train split only."""
    per_split = {"train": [(label, [(s, _split(_run(centre + spread * (s - 1)), "train")) for s in range(3)])
                           for label, (centre, spread) in spec.items()]}  # fmt: skip
    return summary_data(per_split, scalars=("s_all", "jerk_max"), reps=300)


def test_bold_only_where_the_best_interval_clears_every_other():
    data = _methods({"A": (0.10, 0.001), "B": (0.40, 0.001), "C": (0.41, 0.001)})
    assert data["best"]["train"]["s_all"] == [0]
    close = _methods({"A": (0.10, 0.05), "B": (0.12, 0.05)})
    assert close["best"]["train"]["s_all"] == []


def test_a_bound_row_gives_every_row_its_gap_after_the_headline_and_is_no_verdict():
    data = summary_data({"train": [(label, [(s, _split(_run(centre + 0.001 * (s - 1)), "train")) for s in range(3)])
                                   for label, centre in (("bound", 0.10), ("DCT-MARL", 0.20), ("PATH", 0.30))]},
                        scalars=("s_all", "jerk_max"), reps=200, bound="bound")  # fmt: skip
    assert [m["key"] for m in data["scalars"]] == ["s_all", "s_all.iqm", "gap", "jerk_max"]
    s = {r["method"]: r["mean"]["s_all"]["value"] for r in data["rows"]}
    for row in data["rows"]:
        assert row["gap_to_bound"] == pytest.approx((s[row["method"]] - s["bound"]) / s["bound"])
    assert summary_cells(data, 1)[2] == (f"{100 * (s['DCT-MARL'] - s['bound']) / s['bound']:+.1f} %", False)
    assert summary_cells(data, 0)[2][0] == "+0.0 %"
    assert {v.scalar for v in verdicts(data, "DCT-MARL", ["PATH"])} == {"s_all", "jerk_max"}  # the gap is derived


def test_verdicts_win_tie_lose_against_the_best_opponent_by_ci_separation():
    # S_i (lower is better): DCT 0.10 ± tiny beats both; jerk grows with the offset: DCT loses on jerk
    data = _methods({"DCT-MARL": (0.10, 0.001), "ACC tuned": (0.30, 0.001), "PATH CACC tuned": (0.20, 0.001)})
    found = {(v.split, v.scalar): v for v in verdicts(data, "DCT-MARL", ["ACC tuned", "PATH CACC tuned"])}
    assert verdict_lines(data, "DCT-MARL", ["ACC tuned"], "tuned classical controller")[0] == (
        "**DCT-MARL beats the best tuned classical controller on string stability on every split.**")
    assert found[("train", "s_all")].outcome == "wins"
    assert found[("train", "s_all")].opponent == "PATH CACC tuned"  # the best opponent on that metric
    assert found[("train", "jerk_max")].outcome == "wins"  # jerk = 2 + offset: lower offset, lower jerk
    worse = _methods({"DCT-MARL": (0.50, 0.001), "PATH CACC tuned": (0.20, 0.001)})
    assert {v.outcome for v in verdicts(worse, "DCT-MARL", ["PATH CACC tuned"])} == {"loses"}
    tie = _methods({"DCT-MARL": (0.20, 0.08), "PATH CACC tuned": (0.21, 0.08)})
    assert {v.outcome for v in verdicts(tie, "DCT-MARL", ["PATH CACC tuned"])} == {"ties"}
    lines = verdict_lines(worse, "DCT-MARL", ["PATH CACC tuned"], "tuned classical controller")
    assert lines[0] == ("**DCT-MARL does not beat the best tuned classical controller on string stability on the "
                        "training profiles.**")
    assert lines[1] == ("Against the best tuned classical controller on each metric and split (by 95 % CI "
                        "separation), DCT-MARL wins 0, ties 0 and loses 2 of 2 comparisons.")  # fmt: skip
    assert lines[2].startswith("On S_i all CAVs on the training profiles, DCT-MARL is beaten by PATH CACC tuned: ")
    assert sum(line.startswith("- **loses** · training profiles · ") for line in lines) == 2
    assert verdict_lines(worse, "DCT-MARL", [], "x") == ["DCT-MARL or every x has no finished evaluation: no verdict."]


def test_every_scalar_has_a_direction_and_a_heading():
    from dct.analysis.summary import scalar_heading

    heads = [scalar_heading({"label": s.label, "unit": s.unit, "lower_is_better": s.lower_is_better})
             for s in SCALARS.values()]  # fmt: skip
    assert heads[:2] == ["S_i all CAVs ↓", "S_i CAV2–5 (secondary) ↓"] and "min gap [m] ↑" in heads and json.dumps(heads)


# --------------------------------------------------------------------------- the report's fair page
@pytest.fixture(scope="module")
def fair_sweeps(tmp_path_factory):
    """A learners' sweep (DCT-MARL x 2 seeds: fake training, evaluated by a PATH CACC) and a classical
    sweep (PATH CACC default and tuned x 2 seeds) on 2 training profiles and the 42-leader test split,
    numpy backend, 100-step windows: every cell evaluated in-process in seconds."""
    from dct.controllers.factory import build_controller
    from dct.loops.evaluate import evaluate
    from tests.test_report import _fake_training

    root = tmp_path_factory.mktemp("fair")
    paper = REPO / "recipes" / "paper"
    common = ("set: {sim.backend: numpy, sim.envs: 1, leader.window_steps: 100, eval.seeds: [0],"
              " eval.profiles: [i80_0400_veh2139, i80_0400_veh368], eval.splits: [test]}\n")  # fmt: skip
    (root / "learn.yaml").write_text(f"name: learn\nbase: {paper / 'dct-marl.yaml'}\naxes: {{seed: [0, 1], algo: [dct-marl]}}\n"
                                     + common)  # fmt: skip
    (root / "classic.yaml").write_text(
        f"name: classic\nbase: {paper / 'dct-marl.yaml'}\n"
        f"algo_files: {{path-cacc-default: {paper / 'path-cacc.yaml'}, path-cacc-tuned: {paper / 'tuned/path-cacc.yaml'}}}\n"
        "axes: {seed: [0, 1], algo: [path-cacc-default, path-cacc-tuned]}\n" + common
    )
    runs_dir = root / "runs"
    ids = []
    for name in ("learn", "classic"):
        state = create_sweep(root / f"{name}.yaml", runs_dir)
        for group, info in state.groups.items():
            if info["learning"]:
                key = next(c["key"] for c in state.cells if c["group"] == group)
                recipe = recipe_from_dict(state.recipes(key)[0])
                tags = {"sweep": state.id, "group": group, "role": "train", "axes": info["values"]}
                info.update(train_run=_fake_training(runs_dir, recipe, tags, 0.0), train_status="done")
        for cell in state.cells:
            recipe = recipe_from_dict(state.recipes(cell["key"])[1])
            # the "learner" drives with PATH CACC's default gains: a controller the tuned one should beat
            driver = recipe_from_dict({**state.recipes(cell["key"])[1], "algo": {"name": "path-cacc"}}) if recipe.is_learning else recipe
            tags = {"sweep": state.id, "cell": cell["key"], "group": cell["group"], "role": "eval", "axes": cell["values"]}
            run = evaluate(recipe, runs_dir, build_controller(driver), tags=tags)
            cell.update(status="done", run=run.id)
        state.save()
        ids.append(state.id)
    return runs_dir, ids


def _md_rows(md: str, title: str) -> list[list[str]]:
    start = md.index(title)
    lines = md[start:].splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("|"))
    table = []
    for line in lines[first + 2:]:
        if not line.startswith("|"):
            break
        table.append([c.strip().replace("**", "") for c in line.strip("|").split(" | ")])
    return table


@pytest.mark.slow  # seconds: eight evaluations over 44 leaders
def test_fair_page_leads_with_the_tuned_vs_learner_table_whose_numbers_are_the_runs_by_hand(fair_sweeps, tmp_path):
    from dct.analysis.compare import format_interval
    from dct.registry import find_run

    runs_dir, ids = fair_sweeps
    md, data = _build(ids, runs_dir, tmp_path)
    first_section = md.split("\n## ")[1]
    assert first_section.startswith("The fair comparison: tuned classical controllers vs every learner")
    table = _md_rows(md, "## The fair comparison")
    assert [r[:3] for r in table] == [["PATH CACC tuned", "training profiles", "2 × 2"], ["", "test split", "2 × 42"],
                                      ["DCT-MARL", "training profiles", "2 × 2"], ["", "test split", "2 × 42"]]  # fmt: skip
    # every S_i cell by hand: each run's metrics.json, per episode the mean over every CAV, per seed the mean,
    # then the mean over the seeds
    for label, (algo, sweep) in {"PATH CACC tuned": ("path-cacc-tuned", ids[1]), "DCT-MARL": ("dct-marl", ids[0])}.items():
        state = open_sweep(runs_dir, sweep)
        runs = [find_run(runs_dir, c["run"]) for c in state.cells if c["values"]["algo"] == algo]
        assert len(runs) == 2
        for split, row in (("train", 0), ("test", 1)):
            per_seed = []
            for run in runs:
                eps = json.loads((run.dir / "metrics.json").read_text())["per_episode"]
                per_seed.append(np.mean([np.mean(ep["metrics"]["string_stability"]) for ep in eps
                                         if (ep["split"] == "test") == (split == "test")]))  # fmt: skip
            k = next(i for i, r in enumerate(data["fair"]["rows"]) if r["method"] == label and r["split"] == split)
            est = data["fair"]["rows"][k]["mean"]["s_all"]
            assert est["value"] == pytest.approx(np.mean(per_seed))
            shown = table[[i for i, r in enumerate(table) if r[0] == label][0] + row][3]
            assert shown == format_interval(est)
    # the verdicts: one per scalar and split, each the CI separation of the two rows it names
    found = verdicts(data["fair"], "DCT-MARL", ["PATH CACC tuned"])
    assert len(found) == 2 * len([m for m in data["fair"]["scalars"] if m["stat"] == "mean"])
    iqm = data["fair"]["rows"][0]["iqm"]["s_all"]  # S_i's IQM beside its mean
    assert table[0][4] == format_interval(iqm) and "S_i all CAVs IQM ↓" in md and "S_i CAV2–5 (secondary) ↓" in md
    s_test = next(v for v in found if v.split == "test" and v.scalar == "s_all")
    assert s_test.outcome == ("wins" if s_test.mine["hi"] < s_test.theirs["lo"] else
                              "loses" if s_test.theirs["hi"] < s_test.mine["lo"] else "ties")  # fmt: skip
    beaten = any(v.outcome != "wins" for v in found if v.scalar == "s_all")
    assert ("**DCT-MARL does not beat the best tuned classical controller on string stability" in first_section) == beaten
    phrase = {"wins": "beats", "ties": "does not separate from", "loses": "is beaten by"}[s_test.outcome]
    assert f"On S_i all CAVs on the test split, DCT-MARL {phrase} PATH CACC tuned" in first_section
    assert f"- **{s_test.outcome}** · test split · S_i all CAVs: DCT-MARL {format_interval(s_test.mine)}" in first_section
    # the defaults join in the table of every method; names say tuned and default
    every = _md_rows(md, "### Every method, default gains too")
    assert {r[0] for r in every if r[0]} == {"PATH CACC default", "PATH CACC tuned", "DCT-MARL"}
    assert "PATH CACC default" not in "\n".join("|".join(r) for r in table)
    tuned = load_recipe_dict(REPO / "recipes/paper/tuned/path-cacc.yaml")["algo"]
    assert f"  - algo `path-cacc-tuned`: `{json.dumps(tuned)}`" in md  # the budget section names the gains


def _build(ids, runs_dir, tmp_path):
    from dct.report import build_report

    return build_report(ids, runs_dir, tmp_path / "out")


# one method (PATH CACC) from two recipes: the recipe name tells them apart
DEFAULT_ROW, TUNED_ROW = "PATH CACC (recipe classic-path-cacc-default)", "PATH CACC (recipe classic-path-cacc-tuned)"


@pytest.mark.slow  # seconds: the fixture's evaluations
def test_compare_json_has_the_side_by_side_summary_of_the_same_numbers(fair_sweeps, monkeypatch):
    from typer.testing import CliRunner

    from dct.analysis import compare
    from dct.cli.main import app

    runs_dir, ids = fair_sweeps
    state = open_sweep(runs_dir, ids[1])
    runs = [c["run"] for c in state.cells]
    entries = []  # review: every split re-read each run's resolved.yaml; now the methods are built once
    real = compare.method_entries
    monkeypatch.setattr(compare, "method_entries", lambda r: entries.append(len(r)) or real(r))
    result = CliRunner().invoke(app, ["compare", *runs, "--json", "--runs-dir", str(runs_dir)])
    assert result.exit_code == 0, result.output
    assert entries == [len(runs)]
    out = json.loads(result.output)
    rows = out["summary"]["rows"]
    assert [(r["method"], r["split"]) for r in rows] == [
        (DEFAULT_ROW, "train"), (DEFAULT_ROW, "test"), (TUNED_ROW, "train"), (TUNED_ROW, "test")]
    assert all(r["size"]["n_seeds"] == 2 for r in rows)
    text = CliRunner().invoke(app, ["compare", *runs, "--runs-dir", str(runs_dir)], env={"COLUMNS": "200"}).output
    assert "training profiles and test split side by side" in text and "2×42" in text
    assert f"│ {TUNED_ROW} " in text  # labels whole on a wide terminal
    narrow = CliRunner().invoke(app, ["compare", *runs, "--runs-dir", str(runs_dir)], env={"COLUMNS": "80"}).output
    head = narrow.split("dct compare ·")[1]  # the summary table and its caption
    assert max(len(line) for line in head.splitlines()) <= 80
    assert f"1. {DEFAULT_ROW} · 2. {TUNED_ROW}" in " ".join(head.split())


def test_every_plain_dct_marl_row_of_a_report_gets_its_own_verdict():
    from dct.report.fair import subject_labels
    from dct.report.rows import Row

    rows = [Row("a", "dct-marl", "DCT-MARL [resid-300k]"), Row("b", "dec-marl", "DEC-MARL"),
            Row("c", "dct-marl", "DCT-MARL [resid-lrdecay-300k]"), Row("d", "dct-marl", "DCT-MARL tuned", "tuned"),
            Row("e", "dct-marl", "DCT-MARL seed=…", plain=False)]  # fmt: skip
    assert subject_labels(rows) == ["DCT-MARL [resid-300k]", "DCT-MARL [resid-lrdecay-300k]"]
    assert subject_labels(rows[1:2]) == []
