"""CLI polish: choices validated in one line, --json everywhere, figure formats, help text, readable tables."""

import json
import subprocess
import sys

import numpy as np
import pytest
import typer
from rich.console import Console
from typer.testing import CliRunner

from dct.cli.main import app

RUNNER = CliRunner()
SMALL = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.seeds=[0]", "--set", "leader.window_steps=40"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    ids = []
    for recipe in ("recipes/demo/path-cacc.yaml", "recipes/demo/dwoc.yaml"):
        res = RUNNER.invoke(app, ["eval", recipe, *SMALL, "-q", "--runs-dir", str(root)])
        assert res.exit_code == 0, res.output
        ids.append(res.output.split("eval run ")[1].split()[0])
    return root, ids


def run(*args, code=0):
    res = RUNNER.invoke(app, [str(a) for a in args])
    assert res.exit_code == code, (res.output, res.exception)
    return res.output


@pytest.mark.parametrize("args", [
    ("compare", "a", "b", "--metric", "bogus"),
    ("runs", "--status", "bogus"),
    ("runs", "--kind", "bogus"),
    ("export", "a", "--format", "xls"),
    ("runs", "--no-such-option"),
])
def test_bad_choices_exit_2_with_one_line(args):
    out = run(*args, code=2)
    assert out.count("\n") == 1 and out.startswith("error:") and "╭" not in out
    if "--metric" in args:
        assert "string_stability" in out and "min_gap_m" in out  # the valid names


def test_metric_choices_listed_in_help_and_no_bool_on_flags():
    out = run("compare", "--help")
    assert "rms_jerk_mps3" in out and "episode_return" in out
    for cmd in ("compare", "runs", "show", "export", "replay", "train", "eval", "heatmap", "channel"):
        assert "<bool>" not in run(cmd, "--help"), cmd
    assert "--show-completion" in run("--help")  # shell completion is on


def test_help_paragraphs_have_no_hard_wraps():
    group = typer.main.get_command(app)
    ctx = typer.Context(group)
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        for para in (cmd.help or "").split("\n\n"):
            lines = para.split("\n")
            assert all(line.startswith(("-", "*", " ")) for line in lines[1:]), (name, para)


@pytest.mark.slow  # a process
def test_python_dash_m_dct():
    done = subprocess.run([sys.executable, "-m", "dct", "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "replay" in done.stdout and "export" in done.stdout


def test_compare_table_keeps_method_names_whole_at_80_columns():
    from dct.analysis.compare import compare_table

    cell = {"mean": [0.1234] * 5, "ci95": [0.01] * 5, "n": [3] * 5}
    metrics = {"cavs": [f"CAV{i}" for i in range(1, 6)], "metrics": {"string_stability": cell, "comfort": cell}}
    labels = ["paper-dct-marl·a1b2c3", "paper-dec-marl·d4e5f6"]
    console = Console(width=80, record=True)
    console.print(compare_table([(k, metrics) for k in labels], ("string_stability", "comfort"), width=80))
    text = console.export_text()
    assert all(label in text for label in labels)
    assert max(len(line) for line in text.splitlines()) <= 80
    wide = Console(width=160, record=True)
    wide.print(compare_table([(k, metrics) for k in labels], ("string_stability", "comfort"), width=160))
    text = wide.export_text()
    assert "0.123 ± 0.010" in text and "Metric" in text


def test_seed_compare_table_keeps_method_names_whole_at_80_columns():
    from dct.analysis.compare import seed_compare_table

    est = {"value": 0.1234, "lo": 0.1111, "hi": 0.1357}
    names = ["paper-dct-marl", "paper-dec-marl"]
    block = {"label": "String stability S_i", "unit": "", "lower_is_better": True,
             "rows": [{"method": n, "mean": [est] * 5} for n in names], "best": [[0]] * 5}
    data = {"cavs": [f"CAV{i}" for i in range(1, 6)], "stat": "mean", "metrics": {"string_stability": block},
            "methods": [{"label": n, "n_seeds": 3, "episodes_per_seed": [18] * 3, "unit": "seeds"} for n in names]}
    console = Console(width=80, record=True)
    console.print(seed_compare_table(data, width=80))
    text = console.export_text()
    assert all(n in text for n in names) and "[0.111," in text and "…" not in text
    assert max(len(line) for line in text.splitlines()) <= 80


def test_comfort_bars_zoom_to_their_band_and_dark_cells_get_white_labels():
    from matplotlib import colormaps

    from dct.analysis.heatmap import _shade, label_colour
    from dct.analysis.plots import _zoom_band

    lo, hi = _zoom_band(np.array([0.97, 0.975]), np.array([0.98, 0.99]))
    assert 0.9 < lo < 0.97 and 0.99 < hi < 1.0
    assert _zoom_band(np.array([-0.1, 0.2]), np.array([0.1, 0.5])) is None  # around 0: bars from 0
    assert _zoom_band(np.array([0.1, 0.5]), np.array([0.2, 2.0])) is None  # wide spread: from 0
    blues = colormaps["Blues"]
    assert label_colour(blues(1.0)) == "white" and label_colour(blues(0.0)) == "black"
    assert _shade(0.9).color.name == "white" and _shade(0.1).color.name == "black"


def test_json_outputs_parse(runs, tmp_path):
    root, (a, b) = runs
    shown = json.loads(run("show", a, "--json", "--runs-dir", root))
    assert shown["run"]["id"] == a and "log.mcap" in shown["files"] and shown["metrics"]["episodes"] == 1
    cmp = json.loads(run("compare", a, b, "--json", "--metric", "comfort", "--runs-dir", root))
    assert list(cmp["metrics"]) == ["comfort"] and cmp["run_ids"] == [a, b]
    heat = json.loads(run("heatmap", b, "--json", "--out", tmp_path / "h.svg", "--runs-dir", root))
    values = heat["frequency"]["values"]
    assert values[0][0] is None and len(values) == len(heat["vehicles"]) == 6  # the leader's column is null
    assert (tmp_path / "h.svg").read_text().lstrip().startswith("<?xml")
    ch = json.loads(run("channel", "recipes/demo/dwoc.yaml", "--steps", "20", "--envs", "1", "--json",
                        "--out", tmp_path / "c.png"))
    assert 0 <= ch["loss_rate"] <= 1 and set(ch["pdr_at_m"]) >= {"25", "500"}


@pytest.mark.slow  # seconds: kept out of the fast subset
def test_figure_format_from_suffix_and_dpi(runs, tmp_path):
    root, (a, b) = runs
    run("heatmap", a, "--out", tmp_path / "h.pdf", "--runs-dir", root)
    assert (tmp_path / "h.pdf").read_bytes()[:4] == b"%PDF"
    run("heatmap", a, "--out", tmp_path / "lo.png", "--dpi", "50", "--runs-dir", root)
    run("heatmap", a, "--out", tmp_path / "hi.png", "--dpi", "200", "--runs-dir", root)

    def png_width(p):
        return int.from_bytes(p.read_bytes()[16:20], "big")

    assert png_width(tmp_path / "hi.png") > 3 * png_width(tmp_path / "lo.png")
    out = run("heatmap", a, "--out", tmp_path / "h.jpg", "--runs-dir", root, code=2)
    assert ".png, .pdf, .svg" in out and out.count("\n") == 1
    out = run("compare", a, b, "--out", tmp_path / "cmp", "--figure-format", "svg", "--runs-dir", root)
    assert (tmp_path / "cmp" / "metrics.svg").is_file() and (tmp_path / "cmp" / "traces.svg").is_file()
    assert "episode 0" in out  # which episode the traces figure shows
    traces_svg = (tmp_path / "cmp" / "traces.svg").read_text()
    assert "episode 0" in traces_svg
