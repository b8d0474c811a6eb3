"""The CLI end to end: eval -> runs -> show -> heatmap -> compare, and its one-line errors."""

import json
import os
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from dct.cli.main import app

RUNNER = CliRunner()
SMALL = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.seeds=[0]", "--set", "leader.window_steps=100"]


def dct(*args, code=0):
    res = RUNNER.invoke(app, list(args))
    assert res.exit_code == code, (res.output, res.exception)
    return res


@pytest.fixture
def two_runs(runs_dir):
    dct("eval", "recipes/demo/path-cacc.yaml", *SMALL, "-q")
    dct("eval", "recipes/demo/dwoc.yaml", *SMALL, "-q")
    rows = json.loads(dct("runs", "--json").output)
    return runs_dir, {r["recipe"]: r["id"] for r in rows}


@pytest.mark.slow
def test_eval_runs_show_heatmap_compare(two_runs, tmp_path):
    runs_dir, ids = two_runs
    assert set(ids) == {"demo-path-cacc", "demo-dwoc"}
    for rid in ids.values():
        folder = runs_dir / rid
        assert (folder / "log.mcap").is_file() and not (folder / "log.mcap.partial").exists()
        assert json.loads((folder / "run.json").read_text())["status"] == "done"
        metrics = json.loads((folder / "metrics.json").read_text())
        assert metrics["episodes"] == 1
    out = dct("show", ids["demo-dwoc"][:22]).output
    assert "log.mcap" in out and "String" in out
    out = dct("runs", "--status", "done", "--recipe", "demo-dwoc").output
    assert ids["demo-dwoc"] in out and ids["demo-path-cacc"] not in out
    res = dct("heatmap", ids["demo-dwoc"])
    png = runs_dir / ids["demo-dwoc"] / "figures" / "heatmap.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "CAV5" in res.output
    out_dir = tmp_path / "cmp"
    res = dct("compare", ids["demo-path-cacc"], ids["demo-dwoc"], "--out", str(out_dir))
    assert "String" in res.output and (out_dir / "metrics.png").is_file() and (out_dir / "traces.png").is_file()


def test_eval_run_reuses_a_runs_recipe_with_overrides(two_runs):
    runs_dir, ids = two_runs
    dct("eval", "--run", ids["demo-path-cacc"], "--set", "eval.seeds=[0, 1]", "-q")
    rows = json.loads(dct("runs", "--json", "--recipe", "demo-path-cacc").output)
    child = [r for r in rows if r.get("parent") == ids["demo-path-cacc"]]
    assert len(child) == 1
    assert json.loads((runs_dir / child[0]["id"] / "metrics.json").read_text())["episodes"] == 2


def test_bad_recipe_key_exits_2_naming_the_field(tmp_path, runs_dir):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nalgo: {name: acc}\nchanel: {model: ideal}\n")
    res = dct("recipe", "check", str(bad), code=2)
    assert "chanel" in res.output and "Traceback" not in res.output
    res = dct("eval", str(bad), code=2)
    assert "chanel" in res.output
    assert not runs_dir.exists() or not any(runs_dir.iterdir())  # nothing half-written


def test_unknown_ambiguous_and_path_like_run_ids(two_runs):
    runs_dir, ids = two_runs
    assert "no run matches" in dct("show", "zzz", code=2).output
    res = dct("show", "2", code=2)
    assert "matches 2 runs" in res.output
    for evil in ("../etc", "a/b", ".hidden"):
        assert "not a run id" in dct("show", evil, code=2).output


def test_recipe_check_and_schema():
    out = dct("recipe", "check", "recipes/demo/dwoc.yaml", "--set", "algo.predecessors=2").output
    assert "predecessors: 2" in out
    schema = json.loads(dct("recipe", "schema").output)
    assert "properties" in schema


@pytest.mark.slow
def test_console_script_prints_one_line_error_without_traceback(tmp_path):
    env = {**os.environ, "DCT_RUNS_DIR": str(tmp_path / "runs")}
    res = subprocess.run([sys.executable, "-m", "dct.cli.main", "show", "nope"], capture_output=True, text=True, env=env)
    assert res.returncode == 2
    assert res.stderr.strip().startswith("error:") and "Traceback" not in res.stderr


@pytest.mark.slow
def test_channel_command_reports_loss_pdr_delay_and_writes_png(tmp_path):
    png = tmp_path / "ch.png"
    res = dct("channel", "recipes/paper/dwoc.yaml", "--steps", "60", "--envs", "2", "--out", str(png))
    assert "1-hop" in res.output and "packet delivery ratio" in res.output and "mean" in res.output
    assert png.read_bytes()[:4] == b"\x89PNG"
    # without --out the figure goes under the registry folder, never the working directory
    dct("channel", "recipes/demo/dwoc.yaml", "--steps", "20", "--envs", "1", "--runs-dir", str(tmp_path / "runs"))
    assert (tmp_path / "runs" / "channel" / "demo-dwoc.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_sumo_fcd_writes_one_file_per_seed_batch(runs_dir, tmp_path):
    fcd = tmp_path / "fcd.xml"
    # one leader and no test split (its 42 leaders in SUMO were most of this test's time): two seeds
    # are two batches all the same
    dct("eval", "recipes/paper/path-cacc.yaml", "--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.splits=[]",
        "--set", "eval.seeds=[0, 1]", "--set", "leader.window_steps=30", "--sumo-fcd", str(fcd), "-q")
    assert sorted(p.name for p in tmp_path.glob("fcd*")) == ["fcd.seed0.xml", "fcd.seed1.xml"]
    for seed in (0, 1):
        text = (tmp_path / f"fcd.seed{seed}.xml").read_text()
        assert "<fcd-export" in text and "timestep" in text


def test_stress_prints_the_table_and_writes_rows(runs_dir, tmp_path):
    out = tmp_path / "stress.json"
    # the ACC fallback (degraded: acc) collides behind this brake without the safety layer; the kalman mode does not
    res = dct("stress", "recipes/demo/path-cacc.yaml", "--leader", "stress-brake-30-0", "--condition", "blackout",
              "--set", "algo.degraded=acc", "--out", str(out), "-q")
    assert "blackout" in res.output
    rows = json.loads(out.read_text())
    assert [(r["condition"], r["safety"]) for r in rows] == [("blackout", True), ("blackout", False)]
    assert rows[0]["collisions"] == 0 and rows[1]["collisions"] > 0
    assert not runs_dir.exists() or not list(runs_dir.iterdir())  # the suite registers nothing
    for option, value, listed in (("--condition", "nope", "'nominal', 'blackout'"), ("--safety", "maybe", "'both', 'on', 'off'")):
        lines = dct("stress", "recipes/demo/path-cacc.yaml", option, value, code=2).stderr.splitlines()
        assert len(lines) == 1 and f"'{option}'" in lines[0] and f"'{value}' is not one of {listed}" in lines[0]
