"""The sweep report: every section present, numbers equal compare_data of the same runs, 'not run' gaps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dct.analysis.compare import compare_data
from dct.analysis.loaders import load_traces, run_label
from dct.analysis.metrics import METRICS, run_metrics
from dct.controllers.cacc import PathCacc
from dct.core.recipe import PathCaccConfig, recipe_from_dict, recipe_to_yaml
from dct.loops.evaluate import DecisionTimer, evaluate, total_eval_steps
from dct.record.writer import McapRecorder
from dct.registry import create_run, find_run, list_runs
from dct.report import ALL_METRICS, build_report, grid_point, reward_band, write_report
from dct.sweep import create_sweep, open_sweep

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "recipes" / "sweeps" / "tiny.yaml"
SECTIONS = (
    "## The fair comparison", "## Table II", "## Table III", "## Every method and metric", "## Seed-level statistics",
    "## Where DCT-MARL is best per CAV",
    "## Per-CAV comparison figure", "## Reward curves of the learning methods", "## Velocity and acceleration traces",
    "## DCT-MARL communication heatmap", "## Decision time per step", "## Robustness: packet loss × delay",
    "## Appendix: every eval run",
)  # fmt: skip
LABEL_TO_METRIC = {m.label: name for name, m in METRICS.items()}


def _section(md: str, title: str) -> list[str]:
    start = md.index(title)
    end = md.find("\n## ", start + 1)
    return md[start : end if end > 0 else None].splitlines()


def _parse_table(lines: list[str]) -> dict[tuple[str, str], list[tuple[float, float | None] | None]]:
    """(metric name, row label) -> per-CAV (mean, ci) parsed from the first Markdown table in lines."""
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    stop = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    rows = lines[start + 2 : stop]
    first = 3 if "seeds × ep." in lines[start] else 2  # the CAV columns after Metric, Method (and size)
    out, metric = {}, None
    for line in rows:
        cells = [c.strip().replace("**", "") for c in line.strip("|").split(" | ")]
        if cells[0]:
            metric = LABEL_TO_METRIC[cells[0].rsplit(" ", 1)[0].split(" [")[0]]
        values = []
        for text in cells[first:]:
            if text in ("", "not run"):
                values.append(None)
                continue
            parts = [p.strip() for p in text.split("±")]
            values.append((float(parts[0]), float(parts[1]) if len(parts) > 1 else None))
        out[(metric, cells[1])] = values
    return out


def _close(shown: float, exact: float, text_decimals: int = 3) -> bool:
    return abs(shown - exact) <= 0.5 * 10.0**-text_decimals + 1e-9


def _check_against(table: dict, expected: dict, labels: list[str]) -> int:
    """Every parsed cell equals compare_data's mean and CI to the printed precision; returns cells checked."""
    checked = 0
    for name, block in expected["metrics"].items():
        for row in block["rows"]:
            assert row["run"] in labels
            shown = table[(name, row["run"])]
            for i, (mean, ci) in enumerate(zip(row["mean"], row["ci95"], strict=True)):
                if mean is None:
                    assert shown[i] is None
                    continue
                decimals = 1 if abs(mean) >= 100 else 3
                assert _close(shown[i][0], mean, decimals), (name, row["run"], i)
                assert (shown[i][1] is None) == (ci is None)
                if ci is not None:
                    assert _close(shown[i][1], ci, decimals)
                checked += 1
    return checked


def _eval_runs(runs_dir: Path, sweep_id: str, algo: str) -> list:
    rows = [r for r in list_runs(runs_dir) if (r.get("tags") or {}).get("sweep") == sweep_id
            and r["tags"]["axes"]["algo"] == algo and r["tags"]["role"] == "eval"]  # fmt: skip
    return [find_run(runs_dir, r["id"]) for r in sorted(rows, key=lambda r: r["id"])]


@pytest.mark.slow  # the tiny fixture runs a sweep: spawned cell processes
def test_report_of_the_tiny_sweep_has_every_section_and_compare_numbers(tiny, tmp_path):
    runs_dir, sweep_id = tiny
    md, data = build_report([sweep_id], runs_dir, tmp_path / "out", command="dct report X --out Y")
    for title in SECTIONS:
        assert title in md, title
    assert md.index("```") < md.index("## Sweeps") and "dct sweep recipes/sweeps/tiny.yaml --jobs 2" not in md
    assert "dct report X --out Y" in md.split("## Sweeps")[0]
    # pooled over seeds x episodes: compare_data on run_metrics of every episode of the method's runs
    pooled = []
    for algo, label in (("path-cacc", "PATH CACC"), ("dwoc", "DWOC")):
        runs = _eval_runs(runs_dir, sweep_id, algo)
        assert len(runs) == 2
        traces = [t for run in runs for t in load_traces(run, topics=())[0]]
        pooled.append((label, run_metrics(traces, dt_s=0.1)))
    table = _parse_table(_section(md, "## Every method and metric"))
    assert _check_against(table, compare_data(pooled, ALL_METRICS), ["PATH CACC", "DWOC"]) == 2 * 6 * 5
    assert table[("string_stability", "DCT-MARL")] == [None] * 5  # not run
    every = "\n".join(_section(md, "## Every method and metric"))
    assert "| PATH CACC | 2 × 1 |" in every and "| DCT-MARL |  | not run |" in every  # seeds × episodes on every table
    table2 = _parse_table(_section(md, "## Table II"))
    assert _check_against(table2, compare_data(pooled, ("string_stability", "comfort")), ["PATH CACC", "DWOC"])
    # per run: exactly what `dct compare` computes for each run
    per_run = [(run_label(r), run_metrics(load_traces(r, topics=())[0], dt_s=0.1))
               for algo in ("path-cacc", "dwoc") for r in _eval_runs(runs_dir, sweep_id, algo)]  # fmt: skip
    appendix = _parse_table(_section(md, "## Appendix"))
    assert _check_against(appendix, compare_data(per_run, ALL_METRICS), [lab for lab, _ in per_run]) == 4 * 6 * 5
    # sections without data say so; the tiny cells sit on the robustness grid at 10 % / 100 ms
    assert "DCT-MARL: not run." in _section(md, "## DCT-MARL communication heatmap")[2]
    assert "not run." in "\n".join(_section(md, "## Reward curves"))
    robust = "\n".join(_section(md, "## Robustness"))
    assert "| 10 % |" in robust and "100 ms" in robust and "**DWOC**" in robust and "**PATH CACC**" in robust
    assert "2 seed(s), 2 episodes per point" in robust  # seeds 0 and 1, one episode each
    assert "D3PG" in robust.split("robustness.png")[1]  # listed as not run
    s5 = data["rows"]["DWOC"]["metrics"]["string_stability"]["mean"][-1]
    assert f"{s5:.3g} (0)" in robust
    for png in ("comparison.png", "traces.png", "robustness.png"):
        assert (tmp_path / "out" / png).stat().st_size > 1000
    assert not (tmp_path / "out" / "heatmap.png").exists()


@pytest.mark.slow  # the tiny fixture runs a sweep: spawned cell processes
def test_missing_cells_read_not_run_and_pool_what_finished(tiny, tmp_path):
    runs_dir, sweep_id = tiny
    state = open_sweep(runs_dir, sweep_id)
    copy_dir = runs_dir / "sweeps" / (sweep_id[:-6] + "ffffff")
    copy_dir.mkdir()
    data = json.loads(json.dumps(state.data))
    data["id"] = copy_dir.name
    for cell in data["cells"]:
        if cell["values"]["algo"] == "dwoc" or cell["values"]["seed"] == 1:
            cell.update(status="failed", error="boom")
    (copy_dir / "sweep.json").write_text(json.dumps(data))
    path = write_report([copy_dir.name], runs_dir, tmp_path / "out")
    md = path.read_text()
    for title in SECTIONS:
        assert title in md
    table = _parse_table(_section(md, "## Every method and metric"))
    assert table[("comfort", "DWOC")] == [None] * 5
    shown = table[("comfort", "PATH CACC")]
    assert all(v is not None and v[1] is None for v in shown)  # one run, one episode: no CI
    assert "cell algo=dwoc,seed=0: failed (boom)" in md


@pytest.mark.slow  # the tiny fixture runs a sweep: spawned cell processes
def test_a_cell_that_finished_after_sweep_json_lost_track_still_counts(tiny, tmp_path):
    runs_dir, sweep_id = tiny
    state = open_sweep(runs_dir, sweep_id)
    original = state.path.read_text()
    whole, _ = build_report([sweep_id], runs_dir, tmp_path / "whole")
    try:  # a killed parent: its cells ran to the end, sweep.json still says they were running
        for cell in state.cells:
            if cell["values"]["algo"] == "dwoc":
                cell.update(status="running", run=None)
        state.save()
        md, _ = build_report([sweep_id], runs_dir, tmp_path / "lost")
        assert open_sweep(runs_dir, sweep_id).data == state.data  # the report wrote nothing
    finally:
        state.path.write_text(original)
    assert md.split("## ", 2)[2] == whole.split("## ", 2)[2]  # everything after the generation header


# --------------------------------------------------------------------------- a learning method's sections
def _fake_training(runs_dir: Path, recipe, tags: dict, offset: float) -> str:
    """A finished train run whose log holds /train/episode summaries with a rising return."""
    text = recipe_to_yaml(recipe)
    run = create_run(runs_dir, recipe.name, recipe.seed, "train", text, text, tags=tags)
    with McapRecorder(run.log_path, {"id": run.id}, {}) as rec:
        for k in range(30):
            msg = {"env": 0, "episode": k, "step": 100, "profile": "p", "seed": 0, "length_steps": 100,
                   "terminated": False, "returns": [offset - 100 + 3 * k] * 5, "collisions": 0,
                   "env_steps": 100 * (k + 1)}  # fmt: skip
            rec.write("/train/episode", msg, (k + 1) * 10**10)
    run.update(env_steps=3000)
    run.finish("done")
    return run.id


@pytest.fixture(scope="module")
def learning(tmp_path_factory):
    """A sweep with a DCT-MARL group filled the way `dct sweep` would, without training for real: its
    train runs are fake and its eval runs drive the recipe's platoon with PATH CACC."""
    root = tmp_path_factory.mktemp("learn")
    (root / "s.yaml").write_text(
        f"name: learn\nbase: {TINY.parent.parent / 'paper' / 'dct-marl.yaml'}\n"
        "axes: {algo: [dct-marl, path-cacc], seed: [0, 1]}\n"
        "set: {sim.backend: numpy, leader.window_steps: 100, eval.profiles: [i80_0400_veh2139, i80_0400_veh368], eval.splits: [],"
        " eval.seeds: [0]}\n"
    )
    runs_dir = root / "runs"
    state = create_sweep(root / "s.yaml", runs_dir)
    for group, info in state.groups.items():
        if info["learning"]:
            key = next(c["key"] for c in state.cells if c["group"] == group)
            recipe = recipe_from_dict(state.recipes(key)[0])
            tags = {"sweep": state.id, "group": group, "role": "train", "axes": info["values"]}
            info.update(train_run=_fake_training(runs_dir, recipe, tags, 10.0 * recipe.seed), train_status="done")
    for cell in state.cells:
        recipe = recipe_from_dict(state.recipes(cell["key"])[1])
        timer = DecisionTimer(PathCacc(PathCaccConfig(name="path-cacc"), recipe.platoon))
        tags = {"sweep": state.id, "cell": cell["key"], "group": cell["group"], "role": "eval", "axes": cell["values"]}
        run = evaluate(recipe, runs_dir, timer, tags=tags)
        (run.dir / "timing.json").write_text(json.dumps(timer.summary(0.5, total_eval_steps(recipe), 1)))
        cell.update(status="done", run=run.id)
    state.save()
    return runs_dir, state.id


@pytest.mark.slow  # seconds: kept out of the fast subset
def test_learning_sections_reward_curves_heatmap_decision_time(learning, tmp_path):
    runs_dir, sweep_id = learning
    md, _ = build_report([sweep_id], runs_dir, tmp_path / "out")
    curves = "\n".join(_section(md, "## Reward curves"))
    assert "reward_curves.png" in curves and "| DCT-MARL | 2 |" in curves
    assert "DEC-MARL, LEB-MARL, D3PG: not run." in curves
    heat = "\n".join(_section(md, "## DCT-MARL communication heatmap"))
    assert "heatmap.png" in heat and "| Leader | — |" in heat and "(4 episodes" in heat
    timing = [line for line in _section(md, "## Decision time") if line.startswith("| DCT-MARL")]
    assert timing and timing[0].split(" | ")[4] == "6"
    assert "- String stability S_i: DCT-MARL best on" in md
    budget = "\n".join(_section(md, "## Sweeps and budget"))
    assert "training algo=dct-marl,seed=0" in budget and "3000 of 1000000 env steps" in budget
    assert "not run (no eval run on the abstract channel" in md  # cv2x: no grid point
    for png in ("reward_curves.png", "heatmap.png", "traces.png", "comparison.png"):
        assert (tmp_path / "out" / png).stat().st_size > 1000


def test_reward_band_bins_seeds_into_mean_and_range():
    a = (np.array([10.0, 20, 30, 40]), np.array([1.0, 2, 3, 4]))
    b = (np.array([10.0, 20, 30, 40]), np.array([3.0, 4, 5, np.nan]))
    x, mean, low, high = reward_band([a, b], bins=2)
    assert np.allclose(x, [10, 30])
    # bin 0 holds steps < 20 -> 10 (a: 1, b: 3); bin 1 holds 20..40 (a: 2,3,4 -> 3; b: 4,5 -> 4.5)
    assert np.allclose(mean, [2.0, 3.75]) and np.allclose(low, [1.0, 3.0]) and np.allclose(high, [3.0, 4.5])


def test_grid_point_only_for_bernoulli_constant_abstract_channels():
    base = {"name": "g", "algo": {"name": "acc"}}
    abstract = {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 0.2},
                                                  "delay": {"kind": "constant", "ms": 200}}}  # fmt: skip
    assert grid_point(recipe_from_dict({**base, "channel": abstract})) == (0.2, 200.0)
    none = {"model": "abstract", "abstract": {"loss": {"kind": "none"}, "delay": {"kind": "none"}}}
    assert grid_point(recipe_from_dict({**base, "channel": none})) == (0.0, 0.0)
    layered = {**abstract, "impair": {"loss": {"kind": "bernoulli", "p": 0.1}}}
    assert grid_point(recipe_from_dict({**base, "channel": layered})) is None
    assert grid_point(recipe_from_dict({**base, "channel": {"model": "cv2x"}})) is None


@pytest.mark.slow  # seconds: kept out of the fast subset
def test_seed_level_section_counts_seeds_and_matches_seed_compare_data(learning, tmp_path):
    from dct.analysis.compare import format_interval, seed_compare_data
    from dct.report.rows import gather
    from dct.report.seed_stats import SEED_METRICS, row_methods
    from dct.sweep import open_sweep

    runs_dir, sweep_id = learning
    md, _ = build_report([sweep_id], runs_dir, tmp_path / "out")
    section = _section(md, "## Seed-level statistics")
    rows = [line for line in section if line.startswith("| ") and "|---" not in line][1:]
    dct_row = next(line for line in rows if "| DCT-MARL |" in line)
    cells = [c.strip() for c in dct_row.strip("|").split(" | ")]
    assert cells[2] == "2 × 2"  # two seeds of the learning fixture, 2 profiles x 1 eval seed each
    methods = row_methods(gather([open_sweep(runs_dir, sweep_id)], runs_dir, tmp_path / "g").rows)
    data = seed_compare_data(methods, SEED_METRICS)
    k = next(i for i, (label, _) in enumerate(methods) if label == "DCT-MARL")
    expected = [format_interval(e) for e in data["metrics"]["string_stability"]["rows"][k]["mean"]]
    assert [c.replace("**", "") for c in cells[3:]] == expected
    assert "P(DCT-MARL improves on PATH CACC) =" in "\n".join(section)


@pytest.mark.slow  # seconds: kept out of the fast subset
def test_stress_section_only_when_asked_and_one_row_per_method_condition_and_layer(tiny, tmp_path, monkeypatch):
    import dct.report.stress as report_stress

    runs_dir, sweep_id = tiny
    md, _ = build_report([sweep_id], runs_dir, tmp_path / "plain")
    assert "## Stress suite" not in md
    calls = []

    on_rows = []

    def two_conditions(recipe, make, **kw):  # the suite cut to one leader and two conditions: seconds
        calls.append(kw["label"])
        from dct.loops.stress import stress_rows

        rows = stress_rows(recipe, make, leaders=["stress-brake-20-2"], conditions=("nominal", "blackout"), **kw)
        on_rows.append({"method": kw["label"], "episodes": sum(r["episodes"] for r in rows if r["safety"])})
        return rows

    monkeypatch.setattr(report_stress, "stress_rows", two_conditions)
    md, _ = build_report([sweep_id], runs_dir, tmp_path / "stress", stress=True)
    lines = [ln for ln in _section(md, "## Stress suite") if ln.startswith("| ") and not ln.startswith("| Method")]
    assert len(lines) == len(calls) * 4 and len(calls) >= 2  # (nominal, blackout) x (on, off) per method
    on = [ln.split(" | ") for ln in lines if " | on | " in ln]
    assert all(cells[4].startswith("0 (") for cells in on)  # the layer keeps every method collision-free
    # the summary table beside the stress table: each method's stress episodes (layer on) after its eval
    summary = [[c.strip() for c in ln.strip("|").split(" | ")] for ln in _section(md, "## The fair comparison")
               if ln.startswith("| ")]  # fmt: skip
    col = next(i for i, c in enumerate(summary[0]) if c.startswith("collisions"))
    stress_rows = [cells for cells in summary if cells[1] == "stress suite"]
    assert len(stress_rows) == len(calls)
    on_episodes = {r["method"]: r["episodes"] for r in on_rows}
    assert {c[2] for c in stress_rows} == {f"1 × {n} ep." for n in on_episodes.values()}
    assert all(c[col] == "0.000 (0 total; 0 ep. with any)" for c in stress_rows)  # collisions, as the stress table


@pytest.mark.slow  # the tiny fixture runs a sweep
def test_a_report_over_a_damaged_eval_log_says_what_was_lost(tiny, tmp_path):
    """Issue 12: the report reads the damaged log (whatever is whole) and hands the caller one note per run."""
    import shutil

    runs_dir, sweep_id = tiny
    copy = Path(shutil.copytree(runs_dir, tmp_path / "runs"))
    state = open_sweep(copy, sweep_id)
    run_id = next(c["run"] for c in state.data["cells"] if c.get("run"))
    log = copy / run_id / "log.mcap"
    log.write_bytes(log.read_bytes()[:-30])  # the footer is gone: a log cut short
    damage: list[str] = []
    write_report([sweep_id], copy, tmp_path / "out", damage=damage)
    assert len(damage) == 1 and run_id in damage[0] and "bytes unreadable" in damage[0]


@pytest.mark.slow  # the tiny fixture runs a sweep
def test_the_report_reads_each_eval_log_once(tiny, tmp_path, monkeypatch):
    """Review: the tables computed every run's metrics twice and the robustness grid read the logs again
    (the tiny cells are on the grid too), losing what damaged logs had noted."""
    import dct.report.rows as rows_module

    runs_dir, sweep_id = tiny
    reads = []
    real = rows_module.load_traces
    monkeypatch.setattr(rows_module, "load_traces", lambda run, **kw: reads.append(run.id) or real(run, **kw))
    md, _ = build_report([sweep_id], runs_dir, tmp_path / "out")
    assert "| 10 % |" in md  # the grid section was built from the same runs
    assert sorted(reads) == sorted(set(reads)) and len(reads) == 4


def _copy_sweep(runs_dir: Path, sweep_id: str, suffix: str, *, name: str | None = None, seed: int | None = None) -> str:
    """A second sweep record over the same runs, optionally renamed, or keeping only one seed's cells done
    (a spec's seeds run as two sweeps)."""
    state = open_sweep(runs_dir, sweep_id)
    copy_dir = runs_dir / "sweeps" / (sweep_id[:-6] + suffix)
    copy_dir.mkdir()
    data = json.loads(json.dumps(state.data))
    data["id"] = copy_dir.name
    if name is not None:
        data["spec"]["name"] = name
    for cell in data["cells"]:
        if seed is not None and cell["values"]["seed"] != seed:
            cell.update(status="failed", error="not this sweep's seed")
    (copy_dir / "sweep.json").write_text(json.dumps(data))
    return copy_dir.name


@pytest.mark.slow  # the tiny fixture runs a sweep
def test_sweeps_of_one_name_fill_one_row_and_of_two_names_one_row_each(tiny):
    from dct.report.rows import collect_rows

    runs_dir, sweep_id = tiny

    def rows_of(*ids: str) -> dict[str, set[str]]:
        rows = collect_rows([open_sweep(runs_dir, s) for s in ids], runs_dir)
        return {r.label: {run.id for run in r.eval_runs} for r in rows if r.eval_runs}

    seed0, seed1 = (_copy_sweep(runs_dir, sweep_id, f"eeeee{s}", seed=s) for s in (0, 1))
    whole = rows_of(sweep_id)
    assert "PATH CACC" in whole and all(len(runs) == 2 for runs in whole.values())  # two seeds
    assert rows_of(seed0, seed1) == whole  # one row per method, both sweeps' seeds in it, no sweep name
    renamed = _copy_sweep(runs_dir, sweep_id, "eeeee2", name="tiny-b")
    split = rows_of(sweep_id, renamed)
    assert split["PATH CACC [tiny]"] == split["PATH CACC [tiny-b]"] == whole["PATH CACC"]


@pytest.mark.slow  # the tiny fixture runs a sweep
def test_the_robustness_grid_keeps_a_methods_tuned_and_default_variants_apart(tiny):
    from dct.report import robustness_grids

    runs_dir, sweep_id = tiny
    copy = _copy_sweep(runs_dir, sweep_id, "eeeee3", name="tiny-tuned")
    path = runs_dir / "sweeps" / copy / "sweep.json"
    data = json.loads(path.read_text())  # the same runs, as a sweep of a tuned PATH CACC variant
    data["spec"]["algo_files"] = {"path-cacc-tuned": {"name": "path-cacc"}}
    data["spec"]["axes"]["algo"] = ["path-cacc-tuned", "dwoc"]
    for cell in data["cells"]:
        if cell["values"]["algo"] == "path-cacc":
            cell["values"]["algo"] = "path-cacc-tuned"
    path.write_text(json.dumps(data))
    states = [open_sweep(runs_dir, s) for s in (sweep_id, copy)]
    grids = robustness_grids(states, runs_dir, lambda run: json.loads((run.dir / "metrics.json").read_text()))
    assert set(grids) == {("path-cacc", None), ("path-cacc", "tuned"), ("dwoc", None)}
    plain, tuned = grids[("path-cacc", None)], grids[("path-cacc", "tuned")]
    assert plain["n"].sum() == tuned["n"].sum() == 2  # two seeds x one episode each, not pooled into 4
    assert grids[("dwoc", None)]["n"].sum() == 4  # the untuned DWOC of both sweeps: one row, both sweeps


def test_budget_says_running_for_a_training_that_has_no_run_recorded_yet(tmp_path):
    from dct.report.budget import _training_line

    running = {"learning": True, "train_run": None, "train_status": "running"}
    assert _training_line("seed=2,algo=d3pg", running, tmp_path) == "  - training seed=2,algo=d3pg: running"
    pending = {**running, "train_status": "pending"}
    assert _training_line("seed=2,algo=d3pg", pending, tmp_path).endswith(": not run")


def test_budget_gives_each_shipped_training_its_recorded_time_and_the_sweeps_core_hours(tmp_path):
    from dct.policies.catalog import shipped_policies
    from dct.report.budget import _sweep_lines
    from dct.sweep import create_sweep

    state = create_sweep(REPO / "recipes" / "sweeps" / "paper-1m.yaml", tmp_path / "runs", trained_from="policies")
    lines = _sweep_lines(state, tmp_path / "runs")
    walls_s = {p.name: p.meta["training"]["wall_s"] for p in shipped_policies() if p.name.startswith("paper-1m-")}
    assert len(walls_s) == 12
    for name, wall_s in walls_s.items():
        line = next(x for x in lines if f"`{name}`" in x)
        assert f"{wall_s / 60:.1f} min of training" in line
    total = next(x for x in lines if "all 12 trainings together" in x)
    assert f"{sum(walls_s.values()) / 3600:.1f} core-hours" in total


def test_reward_axes_go_symlog_only_when_a_return_reaches_beyond_minus_1e4():
    from dct.analysis.figures import new_figure
    from dct.analysis.plots import symlog_if_wide

    diverged, tracking = np.array([-2.4e6, -3e4, -120.0, np.nan]), np.array([-800.0, -150.0, -90.0])
    ax = new_figure(3, 2).add_subplot()
    assert symlog_if_wide(ax, [tracking, diverged]) and ax.get_yscale() == "symlog"
    ax = new_figure(3, 2).add_subplot()
    assert not symlog_if_wide(ax, [tracking, np.full(3, np.nan)]) and ax.get_yscale() == "linear"


@pytest.mark.slow  # the tiny fixture runs a sweep
def test_a_report_skips_a_damaged_or_corrupt_run_with_a_warning(tiny, tmp_path):
    """Issue 37: a run with a truncated metrics.json, or a corrupt run.json, is left out of the tables
    with one note each for the caller's warning, never dropped without a word."""
    import shutil

    runs_dir, sweep_id = tiny
    copy = Path(shutil.copytree(runs_dir, tmp_path / "runs"))
    state = open_sweep(copy, sweep_id)
    damaged, corrupt = [c["run"] for c in state.data["cells"] if c.get("run")][:2]
    (copy / damaged / "metrics.json").write_bytes((copy / damaged / "metrics.json").read_bytes()[:50])
    (copy / corrupt / "run.json").write_text("{")
    damage: list[str] = []
    write_report([sweep_id], copy, tmp_path / "out", damage=damage)
    assert any(f"skipped run {damaged}: metrics.json is not JSON" in d for d in damage), damage
    assert any(f"skipped run {corrupt} is corrupt" in d for d in damage), damage
