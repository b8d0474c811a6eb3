"""The regime report (`dct report` of a sweep with a regime axis): one cell re-derived from its runs."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import orjson

from dct.registry import find_run
from dct.report import write_report
from dct.report.regimes import EVAL_PENDING, LOWER_BUDGET, TRAINING_PENDING, strip_runs_dir
from dct.sweep import create_sweep, run_sweep

TINY = {"sim": {"backend": "numpy", "envs": 1}, "leader": {"window_steps": 40},
        "eval": {"profiles": ["i80_0400_veh2139", "i80_0400_veh2441"], "seeds": [0]},
        "channel": {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 0.4},
                                                      "delay": {"kind": "constant", "ms": 200}}}}  # fmt: skip


def _regime(headway_s: float) -> str:
    return json.dumps({**TINY, "name": f"h{headway_s}", "algo": {"name": "acc"}, "platoon": {"headway_s": headway_s}})


def _sweep(tmp_path, seeds: str = "[0, 1]"):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nbase: a.yaml\nregimes: {{short: {_regime(0.6)}, long: {_regime(1.0)}}}\n"
                     f"axes:\n  regime: [short, long]\n  seed: {seeds}\n  algo: [oracle-preview, path-cacc, dct-marl]\n")  # fmt: skip
    (tmp_path / "a.yaml").write_text(_regime(1.0))
    return sweep


def _all_cav_s(metrics: dict) -> float:
    """The all-CAV mean S_i of one run, by hand: per episode the mean over its CAVs, then over episodes."""
    return float(np.mean([np.mean(ep["metrics"]["string_stability"]) for ep in metrics["per_episode"]]))


def test_a_regime_page_cell_is_re_derived_from_its_runs_and_learners_read_training_pending(tmp_path):
    runs_dir, out = tmp_path / "runs", tmp_path / "page"
    state = create_sweep(_sweep(tmp_path), runs_dir)
    state = run_sweep(state, runs_dir, jobs=1, train=False, command="dct sweep s.yaml --no-train --runs-dir /x/runs")
    assert state.data["status"] == "training-pending"
    # one evaluation-only cell that never ran (its run gone from the registry, so reconciling cannot find it)
    left = next(c for c in state.cells if c["key"] == "regime=long,seed=1,algo=path-cacc")
    shutil.rmtree(find_run(runs_dir, left["run"]).dir)
    left.update(status="pending", run=None)
    state.save()
    write_report([state.id], runs_dir, out, command=f"dct report {state.id} --out page")
    page = (out / "README.md").read_text()
    rows = {(r["regime"], r["algo"]): r for r in orjson.loads((out / "records.json").read_bytes())["rows"]}

    def runs_of(key_part: str) -> list[dict]:
        return [orjson.loads((find_run(runs_dir, c["run"]).dir / "metrics.json").read_bytes())
                for c in state.cells if c["key"].startswith(key_part) and c["status"] == "done"]  # fmt: skip

    # the short regime's PATH CACC: mean over its two seeds of each seed's all-CAV mean S_i
    path = rows[("short", "path-cacc")]["record"]["splits"]["train"]
    mine = [_all_cav_s(m) for m in runs_of("regime=short,seed=0,algo=path-cacc") + runs_of("regime=short,seed=1,algo=path-cacc")]
    assert len(mine) == 2 and math.isclose(path["s_all"], np.mean(mine), rel_tol=1e-12)
    bound = [_all_cav_s(m) for m in runs_of("regime=short,seed=0,algo=oracle-preview") + runs_of("regime=short,seed=1,algo=oracle-preview")]
    assert math.isclose(path["gap_to_bound"], (np.mean(mine) - np.mean(bound)) / np.mean(bound), rel_tol=1e-9)
    assert path["s_lo"] <= path["s_all"] <= path["s_hi"]
    assert path["s_lo"] < path["s_hi"]  # two seeds that differ: a seed-level interval
    assert f"| PATH CACC | classical | radar + V2V | 2 × 2 | {path['s_all']:.4f} [{path['s_lo']:.4f}, {path['s_hi']:.4f}] |" in page
    # the learner never trained: "training pending", no number; the stopped cell: a labelled lower budget
    assert rows[("short", "dct-marl")]["pending"] == TRAINING_PENDING and rows[("short", "dct-marl")]["record"] is None
    assert TRAINING_PENDING in page and "DCT-MARL: not run (training pending)." in page
    long_path = rows[("long", "path-cacc")]
    assert long_path["lower_budget"] and long_path["record"]["seeds"] == 1 and long_path["planned_seeds"] == 2
    assert "1 of 2 seeds × 2 " + LOWER_BUDGET in page
    # the gap on the long regime is against the bound's seed-0 run only (the seed the row ran)
    long_bound = _all_cav_s(runs_of("regime=long,seed=0,algo=oracle-preview")[0])
    long_mine = _all_cav_s(runs_of("regime=long,seed=0,algo=path-cacc")[0])
    assert math.isclose(long_path["record"]["splits"]["train"]["gap_to_bound"], (long_mine - long_bound) / long_bound, rel_tol=1e-9)
    # the page names the commands that regenerate it, without the machine's runs dir; the figure is there
    assert f"dct report {state.id} --out page" in page and "dct sweep s.yaml --no-train" in page and "/x/runs" not in page
    assert (out / "gap_to_bound.png").stat().st_size > 1000
    assert "## short" in page and "## long" in page and "No DCT-MARL cell has run yet" in page
    assert "On short, **PATH CACC** has the lowest all-CAV mean S_i" in page  # the only deployable that ran


def test_a_row_nothing_finished_of_reads_evaluation_pending():
    from dct.report.regimes import RegimeRow

    row = RegimeRow("r", "acc", "ACC", "acc", "classical", 3, 42, "test", None, EVAL_PENDING)
    assert row.figures is None and not row.lower_budget and row.budget == "0 of 3"
    assert strip_runs_dir("dct sweep x.yaml --jobs 1 --runs-dir /a/b -q") == "dct sweep x.yaml --jobs 1 -q"


def test_a_sweep_created_with_fewer_leaders_is_a_lower_budget_in_every_table(tmp_path):
    from dct.report.regimes import budget_lines, regime_report, render_markdown

    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nbase: a.yaml\nregimes: {{short: {_regime(0.6)}}}\naxes:\n  regime: [short]\n"
                     "  seed: [0]\n  algo: [path-cacc]\n")  # fmt: skip
    (tmp_path / "a.yaml").write_text(_regime(1.0))
    runs_dir = tmp_path / "runs"
    state = create_sweep(sweep, runs_dir, overrides=["eval.profiles=[i80_0400_veh2139]"])
    state = run_sweep(state, runs_dir, jobs=1)
    report = regime_report([state], runs_dir)
    row = report.row("short", "path-cacc")
    assert row.planned_episodes == 2 and row.figures.episodes == 1 and row.lower_budget
    assert row.budget == "1 × 1 of 2 ep. " + LOWER_BUDGET
    lines = budget_lines([state])
    assert len(lines) == 1 and "`--set eval.profiles=[i80_0400_veh2139]`" in lines[0]
    page = render_markdown(report, ["dct sweep s.yaml"], split_name="eval profiles", budget=lines)
    assert lines[0] in page and f"{row.figures.s_all:.4f} {LOWER_BUDGET}" in page  # the matrix marks it too


def _row(regime: str, algo: str, method: str, s: float, half: float, kind: str = "classical"):
    from dct.report.regimes import RegimeRow
    from dct.report.yardsticks import SplitFigures, YardstickRecord

    f = SplitFigures(episodes=42, s_all=s, s_lo=s - half, s_hi=s + half, s_cav2_5=s, per_seed=[s] * 3,
                     gap_to_bound=None, worst_jerk_mps3=0.3, min_gap_m=3.0, collisions=0, episode_s={})
    rec = YardstickRecord(row=algo, method=method, kind=kind, information="", sources=["0", "1", "2"],
                          run_ids=["a", "b", "c"], seeds=3, splits={"test": f})
    return RegimeRow(regime, algo, algo, method, kind, 3, 42, "test", rec, None)


def test_separated_seed_intervals_with_a_paired_difference_that_includes_zero_are_no_win():
    """Two near-deterministic controllers: their seed-level intervals are narrow and apart, yet over the same
    episodes one is better on one leader and worse on the other; the paragraph says the episodes do not
    tell them apart rather than leaving 'the CIs separate' as the last word."""
    import dataclasses

    from dct.report.regimes import RegimeReport, regime_paragraph

    a, b = _row("r", "x", "lqr-cacc", 0.100, 0.001), _row("r", "y", "dmpc-cacc", 0.103, 0.001)
    for row, per_episode in ((a, {"e1": 0.05, "e2": 0.15}), (b, {"e1": 0.08, "e2": 0.126})):
        row.record.splits["test"] = dataclasses.replace(row.figures, episode_s=per_episode)
    text = regime_paragraph(RegimeReport(["s"], ["r"], ["x", "y"], {("r", "x"): a, ("r", "y"): b}, "test"), "r")
    assert "the 95 % CIs separate" in text and "which includes zero): the episodes do not tell the two apart" in text
    b.record.splits["test"] = dataclasses.replace(b.figures, episode_s={"e1": 0.06, "e2": 0.16})
    text = regime_paragraph(RegimeReport(["s"], ["r"], ["x", "y"], {("r", "x"): a, ("r", "y"): b}, "test"), "r")
    assert "which excludes zero)" in text and "do not tell" not in text


def test_the_verdict_says_where_dct_marl_beats_both_yardsticks_with_separated_cis_or_nowhere():
    from dct.methods import BOUND, METHODS, YARDSTICKS, proposed_method
    from dct.report.regimes import RegimeReport, regime_paragraph, verdict_line

    lqr, dmpc = (m for m in YARDSTICKS if not METHODS[m].oracle)
    mine = proposed_method().name

    def report(dct_s: float) -> RegimeReport:
        rows = {}
        for regime, s in (("a", dct_s), ("b", 0.30)):
            for algo, method, value, kind in ((lqr, lqr, 0.20, "yardstick"), (dmpc, dmpc, 0.21, "yardstick"),
                                              ("dct", mine, s, "learned")):  # fmt: skip
                rows[(regime, algo)] = _row(regime, algo, method, value, 0.01, kind)
        return RegimeReport(["x"], ["a", "b"], [lqr, dmpc, "dct"], rows, "test")

    wins = report(0.10)  # clear of both on regime a; far worse on b
    assert verdict_line(wins).startswith(f"**DCT-MARL beats {lqr} and {dmpc} with separated CIs on a (dct)**")
    assert "**dct beats" in regime_paragraph(wins, "a") and "dct does not beat" in regime_paragraph(wins, "b")
    assert "On a, **dct** has the lowest all-CAV mean S_i" in regime_paragraph(wins, "a")
    close = report(0.195)  # inside lqr-cacc's interval: no separation anywhere
    assert verdict_line(close).startswith(f"**DCT-MARL beats {lqr} and {dmpc} with separated CIs nowhere** (of 2 regimes")
    assert "the 95 % CIs overlap" in regime_paragraph(close, "a")
    assert "The preview bound has not run here" in regime_paragraph(close, "a")
    close.rows[("a", "bound")] = _row("a", "bound", BOUND, 0.15, 0.0, "oracle")
    close.algos.append("bound")
    assert "The preview bound is 0.1500." in regime_paragraph(close, "a")
