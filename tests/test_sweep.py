"""Sweeps: the sweep file model, cell expansion, local and Ray execution, tags, resume after a kill."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from dct.errors import RecipeError
from dct.recipe import load_recipe_dict, recipe_from_dict
from dct.registry import create_run, list_runs
from dct.sweep import (
    cell_recipes,
    create_sweep,
    expand_cells,
    load_sweep_file,
    open_sweep,
    reconcile,
    run_sweep,
)

REPO = Path(__file__).resolve().parents[1]
SWEEPS = REPO / "recipes" / "sweeps"
TINY = SWEEPS / "tiny.yaml"
# the two commands as the lead wires them into `dct` (main.py), runnable in a subprocess
CLI = (
    "import typer; from dct.cli.sweep_cmd import sweep_command, report_command; "
    "app = typer.Typer(pretty_exceptions_enable=False); app.command('sweep')(sweep_command); "
    "app.command('report')(report_command); app()"
)


def _app() -> typer.Typer:
    from dct.cli.sweep_cmd import report_command, sweep_command

    app = typer.Typer(pretty_exceptions_enable=False)
    app.command("sweep")(sweep_command)
    app.command("report")(report_command)
    return app


def _tagged(runs_dir: Path, sweep_id: str) -> list[dict]:
    return [r for r in list_runs(runs_dir) if (r.get("tags") or {}).get("sweep") == sweep_id]


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- the file and its cells
def test_paper_sweep_cells_are_exactly_the_paper_recipes():
    spec, base, _ = load_sweep_file(SWEEPS / "paper.yaml")
    cells = expand_cells(spec)
    assert len(cells) == 8 * 3 and len({c.key for c in cells}) == 24
    for cell in cells:
        train, evaluation = cell_recipes(spec, base, cell)
        method, seed = cell.values["algo"], cell.values["seed"]
        expected = load_recipe_dict(REPO / "recipes" / "paper" / f"{method}.yaml")
        expected["seed"] = seed
        got = recipe_from_dict(train).model_dump()
        want = recipe_from_dict(expected).model_dump()
        assert got.pop("name") == f"paper-{method}"
        want.pop("name")
        assert got == want, cell.key
        assert evaluation == train  # no eval overrides in the paper sweep


def test_robustness_cells_share_training_and_set_the_abstract_channel():
    spec, base, _ = load_sweep_file(SWEEPS / "robustness.yaml")
    cells = expand_cells(spec)
    assert len(cells) == 8 * 16 and len({c.group for c in cells}) == 8
    cell = next(c for c in cells if c.values["algo"] == "dct-marl" and c.eval_values["channel.abstract.loss.p"] == 0.4
                and c.eval_values["channel.abstract.delay.ms"] == 300)  # fmt: skip
    train, evaluation = (recipe_from_dict(d) for d in cell_recipes(spec, base, cell))
    assert train.channel.model == "cv2x" and train.sim.backend == "sumo"
    ch = evaluation.channel
    assert (ch.model, ch.abstract.loss.kind, ch.abstract.loss.p) == ("abstract", "bernoulli", 0.4)
    assert (ch.abstract.delay.kind, ch.abstract.delay.ms) == ("constant", 300)
    assert ch.impair.loss.kind == "none" and evaluation.algo.name == "dct-marl"


def test_algo_axis_takes_names_or_whole_sections_and_set_applies_first(tmp_path):
    base = _write(tmp_path / "base.yaml", "name: b\nalgo: {name: dwoc, kp: 0.9}\nsim: {backend: numpy}\n")
    sweep = _write(tmp_path / "s.yaml", f"name: s\nbase: {base.name}\naxes:\n  algo: [acc, {{name: dwoc, kp: 0.1}}]\n"
                   "set: {platoon.tau_s: 0.4, algo.kv: 0.5}\n")  # fmt: skip
    spec, data, _ = load_sweep_file(sweep, overrides=["leader.window_steps=50"])
    first, second = (recipe_from_dict(cell_recipes(spec, data, c)[0]) for c in expand_cells(spec))
    assert first.algo.name == "acc" and first.algo.kv == 0.8  # the axis replaced the section whole
    assert second.algo.kp == 0.1 and second.name == "s-dwoc"
    assert first.platoon.tau_s == 0.4 and first.leader.window_steps == 50


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("name: s\nbase: b.yaml\naxis: {seed: [0]}\n", "axis"),
        ("name: s\nbase: b.yaml\naxes: {seed: []}\n", "no values"),
        ("name: s\nbase: b.yaml\naxes: {seed: [0]}\neval_axes: {algo: [acc]}\n", "algo cannot change"),
        ("name: s\nbase: b.yaml\naxes: {seed: [0, 0]}\n", "repeats"),
        ("name: s\nbase: b.yaml\naxes: {platoon.n_vehicles: [1]}\n", "cell platoon.n_vehicles=1"),
        ("name: s\nbase: missing.yaml\n", "missing.yaml"),
    ],
)
def test_bad_sweep_files_are_refused_before_anything_is_written(tmp_path, body, needle):
    _write(tmp_path / "b.yaml", "name: b\nalgo: {name: acc}\n")
    sweep = _write(tmp_path / "s.yaml", body)
    runs_dir = tmp_path / "runs"
    with pytest.raises(RecipeError, match=needle):
        create_sweep(sweep, runs_dir)
    assert not (runs_dir / "sweeps").exists() or not any((runs_dir / "sweeps").iterdir())


# --------------------------------------------------------------------------- running
@pytest.mark.slow
def test_tiny_sweep_runs_four_tagged_cells_locally(tmp_path):
    runs_dir = tmp_path / "runs"
    result = CliRunner().invoke(_app(), ["sweep", str(TINY), "--jobs", "2", "--runs-dir", str(runs_dir), "-q"])
    assert result.exit_code == 0, result.output
    state = open_sweep(runs_dir, "2")  # by unique prefix
    assert state.data["status"] == "done" and state.data["commands"][0].startswith("dct sweep")
    assert state.dir.parent == runs_dir / "sweeps"
    rows = list_runs(runs_dir)
    assert len(rows) == 4  # the sweeps/ folder is not mistaken for a run
    tagged = _tagged(runs_dir, state.id)
    assert len(tagged) == 4 and all(r["status"] == "done" and r["kind"] == "eval" for r in tagged)
    by_cell = {r["tags"]["cell"]: r for r in tagged}
    assert set(by_cell) == {c["key"] for c in state.cells}
    for cell in state.cells:
        row = by_cell[cell["key"]]
        assert cell["status"] == "done" and cell["run"] == row["id"]
        assert row["tags"]["axes"] == cell["values"] and row["seed"] == cell["values"]["seed"]
        assert row["recipe"] == f"tiny-{cell['values']['algo']}"
        timing = json.loads((runs_dir / row["id"] / "timing.json").read_text())
        assert timing["act_calls"] == 100 and timing["act_mean_ms"] > 0


def _wait_for(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _done_cells(sweep_path: Path) -> int:
    try:
        return sum(c["status"] == "done" for c in json.loads(sweep_path.read_text())["cells"])
    except (OSError, ValueError):
        return 0


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_resume_after_a_kill_runs_only_the_missing_cells(tmp_path, sig):
    runs_dir = tmp_path / "runs"
    env = {**os.environ, "DCT_RUNS_DIR": str(runs_dir)}
    proc = subprocess.Popen([sys.executable, "-c", CLI, "sweep", str(TINY), "--jobs", "1", "-q"], cwd=REPO,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    try:
        sweep_dir = _wait_for(lambda: next((runs_dir / "sweeps").glob("*/sweep.json"), None), 30, "the sweep")
        _wait_for(lambda: _done_cells(sweep_dir) >= 1, 30, "the first cell")
        os.kill(proc.pid, sig)
        code = proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    sweep_id = sweep_dir.parent.name
    # the running cell notices its sweep is gone (or is told to stop) and ends as interrupted
    _wait_for(lambda: all(r["status"] != "running" for r in _tagged(runs_dir, sweep_id)), 30, "cells to stop")
    if sig == signal.SIGTERM:
        assert code == 130
        assert json.loads(sweep_dir.read_text())["status"] == "interrupted"
    before = {r["tags"]["cell"]: r["id"] for r in _tagged(runs_dir, sweep_id) if r["status"] == "done"}
    assert 1 <= len(before) < 4
    ids_before = {r["id"] for r in list_runs(runs_dir)}

    result = CliRunner().invoke(_app(), ["sweep", "--resume", sweep_id[:18], "--jobs", "2", "-q",
                                         "--runs-dir", str(runs_dir)])  # fmt: skip
    assert result.exit_code == 0, result.output
    state = open_sweep(runs_dir, sweep_id)
    assert state.data["status"] == "done" and len(state.data["commands"]) == 2
    done = [r for r in _tagged(runs_dir, sweep_id) if r["status"] == "done"]
    assert sorted(r["tags"]["cell"] for r in done) == sorted(c["key"] for c in state.cells)  # one each
    new = [r for r in list_runs(runs_dir) if r["id"] not in ids_before]
    assert sorted(r["tags"]["cell"] for r in new) == sorted({c["key"] for c in state.cells} - set(before))
    for key, run_id in before.items():  # finished cells kept their runs
        assert next(c for c in state.cells if c["key"] == key)["run"] == run_id


def test_reconcile_counts_a_finished_run_the_sweep_did_not_record(tmp_path):
    runs_dir = tmp_path / "runs"
    state = create_sweep(TINY, runs_dir)
    cell = state.cells[2]
    run = create_run(runs_dir, "tiny-dwoc", 0, "eval", "x", "x",
                     tags={"sweep": state.id, "cell": cell["key"], "role": "eval"})  # fmt: skip
    run.finish("done")
    reconcile(state, runs_dir)
    assert cell["status"] == "done" and cell["run"] == run.id
    assert [c["status"] for c in state.cells].count("done") == 1


def test_trained_from_reuses_finished_training_of_the_same_experiment(tmp_path):
    base = _write(tmp_path / "b.yaml", "name: b\nalgo: {name: dct-marl}\nsim: {backend: numpy}\n"
                  "leader: {window_steps: 50}\n")  # fmt: skip
    first = _write(tmp_path / "a.yaml", f"name: a\nbase: {base.name}\naxes: {{seed: [0, 1]}}\n")
    second = _write(tmp_path / "r.yaml", f"name: r\nbase: {base.name}\nrole: robustness\naxes: {{seed: [1, 2]}}\n"
                    "eval_axes: {channel.abstract.loss.p: [0.0, 0.5]}\neval_overrides: {channel.model: abstract}\n")  # fmt: skip
    runs_dir = tmp_path / "runs"
    source = create_sweep(first, runs_dir)
    for group in source.groups.values():
        run = create_run(runs_dir, "a-dct-marl", group["values"]["seed"], "train", "x", "x")
        run.finish("done")
        group.update(train_run=run.id, train_status="done")
    source.save()
    state = create_sweep(second, runs_dir, trained_from=source.id)
    assert len(state.cells) == 4 and len(state.groups) == 2
    linked = state.groups["seed=1"]
    assert linked["train_status"] == "done" and linked["reused_from"] == source.id
    assert linked["train_run"] == source.groups["seed=1"]["train_run"]
    assert state.groups["seed=2"]["train_run"] is None  # no seed-2 training to reuse


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (pip install -e .[ray])")
def test_tiny_sweep_through_a_local_ray_with_two_cpus(tmp_path):
    runs_dir = tmp_path / "runs"
    env = {**os.environ, "DCT_RUNS_DIR": str(runs_dir), "RAY_USAGE_STATS_ENABLED": "0"}
    done = subprocess.run([sys.executable, "-c", CLI, "sweep", str(TINY), "--ray", "local", "--jobs", "2", "-q"],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    (state,) = [open_sweep(runs_dir, p.name) for p in (runs_dir / "sweeps").iterdir()]
    assert state.data["status"] == "done" and state.data["backend"] == "ray:local"
    tagged = _tagged(runs_dir, state.id)
    assert len(tagged) == 4 and all(r["status"] == "done" for r in tagged)
    assert len({r["pid"] for r in tagged}) == 4  # one fresh worker process per cell


def test_run_sweep_with_nothing_left_does_nothing(tmp_path):
    runs_dir = tmp_path / "runs"
    state = create_sweep(TINY, runs_dir)
    for cell in state.cells:
        cell["status"] = "done"
    state.save()
    assert run_sweep(state, runs_dir, jobs=1).data["status"] == "done"
    assert list_runs(runs_dir) == []
