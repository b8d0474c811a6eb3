"""Sweeps: the sweep file model, cell expansion, local and Ray execution, tags, resume after a kill."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from dct.core.errors import RecipeError
from dct.core.recipe import AccConfig, DwocConfig, load_recipe, load_recipe_dict, recipe_from_dict
from dct.registry import create_run, list_runs
from dct.sweep import (
    SweepNotFound,
    cell_recipes,
    create_sweep,
    expand_cells,
    find_sweep_dir,
    list_sweeps,
    load_sweep_file,
    open_sweep,
    reconcile,
    run_sweep,
)
from tests.helpers import wait_for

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


def test_a_learning_cell_whose_episodes_cannot_hold_its_blackout_onsets_is_refused(tmp_path):
    _write(tmp_path / "b.yaml", "name: b\nalgo: {name: dct-marl}\n"
           "train: {blackout: {fraction: 0.5, onset_s: [1.0, 8.0]}}\n")  # fmt: skip
    sweep = _write(tmp_path / "s.yaml", "name: s\nbase: b.yaml\naxes: {leader.window_steps: [100, 50]}\n")
    with pytest.raises(RecipeError, match=re.escape("cell leader.window_steps=50: train.blackout.onset_s: high (8.0 s)")):
        create_sweep(sweep, tmp_path / "runs")
    assert not (tmp_path / "runs" / "sweeps").exists() or not any((tmp_path / "runs" / "sweeps").iterdir())


def test_axis_runs_a_slice_of_the_grid_and_the_slice_is_what_resumes(tmp_path):
    runs_dir = tmp_path / "runs"
    state = create_sweep(SWEEPS / "robustness.yaml", runs_dir,
                         axes=["seed=[1, 2]", "algo=[dct-marl, dwoc]", "channel.abstract.delay.ms=[300]"])  # fmt: skip
    assert {(c["values"]["algo"], c["values"]["seed"]) for c in state.cells} == {
        (a, s) for a in ("dct-marl", "dwoc") for s in (1, 2)}
    assert len(state.cells) == 2 * 2 * 4 and {c["eval_values"]["channel.abstract.delay.ms"] for c in state.cells} == {300}
    # the narrowed spec is what sweep.json keeps, so a resume runs the slice, not the file
    again = open_sweep(runs_dir, state.id)
    assert again.spec.axes["seed"] == [1, 2] and again.data["cli_axes"][0] == "seed=[1, 2]"
    assert len(again.cells) == 16


def test_an_algo_slice_drops_the_algo_set_of_the_values_it_leaves_out(tmp_path):
    # regimes.yaml sets a lower budget for leb-marl-100k and d3pg-100k: a slice without them still runs
    state = create_sweep(SWEEPS / "regimes.yaml", tmp_path / "runs",
                         axes=["seed=[0]", "regime=[headway-0.3]", "algo=[oracle-lqr, leb-marl-100k]"])  # fmt: skip
    assert state.spec.algo_set == {"leb-marl-100k": {"train.total_steps": 100000}}
    assert {c["values"]["algo"] for c in state.cells} == {"oracle-lqr", "leb-marl-100k"}
    state = create_sweep(SWEEPS / "regimes.yaml", tmp_path / "runs",
                         axes=["seed=[0]", "regime=[headway-0.3]", "algo=[oracle-lqr]"])  # fmt: skip
    assert state.spec.algo_set == {} and len(state.cells) == 1


@pytest.mark.parametrize(
    ("axes", "needle"),
    [(["platoon.tau_s=[0.4]"], "no such axis (its axes: algo, seed, channel.abstract.loss.p"),
     (["seed=[]"], "no values"), (["seed="], "no values"), (["seed=[1, 1]"], "repeats")],
)  # fmt: skip
def test_axis_names_only_an_axis_of_the_file(tmp_path, axes, needle):
    with pytest.raises(RecipeError, match=re.escape(needle)):
        create_sweep(SWEEPS / "robustness.yaml", tmp_path / "runs", axes=axes)
    assert not (tmp_path / "runs" / "sweeps").exists() or not any((tmp_path / "runs" / "sweeps").iterdir())


def test_axis_is_refused_on_resume_and_recorded_in_the_command(tmp_path):
    result = CliRunner().invoke(_app(), ["sweep", "--resume", "x", "--axis", "seed=[1]",
                                         "--runs-dir", str(tmp_path / "runs")])  # fmt: skip
    assert result.exit_code == 2 and "--axis" in result.output and "not on --resume" in result.output
    from dct.cli.sweep_cmd import _command

    assert _command(("", "sweep"), ("", "s.yaml"), ("--axis", ["seed=[1,2]"])) == "dct sweep s.yaml --axis 'seed=[1,2]'"


# --------------------------------------------------------------------------- one --set grammar
def _one_cell_algo(sweep: Path, sets: list[str]):
    spec, data, _ = load_sweep_file(sweep, overrides=sets)
    (cell,) = expand_cells(spec)
    return recipe_from_dict(cell_recipes(spec, data, cell)[0]).algo


def test_set_means_the_same_to_dct_eval_and_to_a_sweep(tmp_path):
    base = _write(tmp_path / "b.yaml", "name: b\nalgo: {name: dwoc, predecessors: 2, kv: 0.5}\n")
    sweep = _write(tmp_path / "s.yaml", "name: s\nbase: b.yaml\naxes: {seed: [0]}\n")
    # `algo=NAME` is the method with its defaults (the whole section); a dotted leaf keeps the rest
    cases = ((["algo=acc"], AccConfig(name="acc")),
             (["algo.kp=0.7"], DwocConfig(name="dwoc", predecessors=2, kv=0.5, kp=0.7)),
             (["algo=dwoc", "algo.kp=0.7"], DwocConfig(name="dwoc", kp=0.7)))  # fmt: skip
    for sets, want in cases:
        assert load_recipe(base, sets).algo == want, sets
        assert _one_cell_algo(sweep, sets) == want, sets
    # switching only the name keeps dwoc's fields, which ACC does not take: refused by both
    with pytest.raises(RecipeError, match="predecessors"):
        load_recipe(base, ["algo.name=acc"])
    with pytest.raises(RecipeError, match="predecessors"):
        _one_cell_algo(sweep, ["algo.name=acc"])
    for bad in ("algo..kp=1", "algo kp=1", "=1", "algo"):
        with pytest.raises(RecipeError, match="field path|KEY.PATH=VALUE"):
            load_recipe(base, [bad])
        with pytest.raises(RecipeError, match="field path|KEY.PATH=VALUE"):
            load_sweep_file(sweep, [bad])
    with pytest.raises(RecipeError, match="set by the sweep"):  # the sweep names every cell's recipe
        load_sweep_file(sweep, ["name=x"])


def test_dct_recipe_check_takes_set_algo_name(tmp_path):
    from dct.cli.main import app

    base = _write(tmp_path / "b.yaml", "name: b\nalgo: {name: dwoc, predecessors: 2}\n")
    result = CliRunner().invoke(app, ["recipe", "check", str(base), "--set", "algo=acc"])
    assert result.exit_code == 0, result.output
    assert "name: acc" in result.output and "predecessors" not in result.output


def test_dct_recipe_check_checks_a_sweep_file_cell_by_cell(tmp_path):
    """A sweep file given to `dct recipe check` is checked as `dct sweep` checks it (not refused as a recipe
    with extra fields): every cell's recipe, and a bad cell is one line naming it, exit 2."""
    from dct.cli.main import app

    _write(tmp_path / "b.yaml", "name: b\nalgo: {name: dct-marl}\n"
           "train: {blackout: {fraction: 0.5, onset_s: [1.0, 8.0]}}\n")  # fmt: skip
    good = _write(tmp_path / "good.yaml", "name: s\nbase: b.yaml\naxes: {seed: [0, 1], leader.window_steps: [100]}\n")
    # wide: the line holds the whole tmp path (longer in an xdist worker), which rich would break mid-name
    result = CliRunner().invoke(app, ["recipe", "check", str(good)], env={"COLUMNS": "400"})
    assert result.exit_code == 0, result.output
    assert f"ok {good} (sweep s: 2 cell(s), 2 training(s))" in " ".join(result.output.split())
    bad = _write(tmp_path / "bad.yaml", "name: s\nbase: b.yaml\naxes: {leader.window_steps: [100, 50]}\n")
    result = CliRunner().invoke(app, ["recipe", "check", str(bad)])
    assert result.exit_code == 2
    assert "cell leader.window_steps=50: train.blackout.onset_s" in result.output
    assert "Extra inputs" not in result.output and "ok " not in result.output


# --------------------------------------------------------------------------- sweep folders
def _fake_sweep(root: Path, sweep_id: str) -> None:
    (root / sweep_id).mkdir(parents=True)
    (root / sweep_id / "sweep.json").write_text("{}")


def test_sweep_ids_resolve_like_run_ids(tmp_path):
    root = tmp_path / "runs" / "sweeps"
    for k in range(12):
        _fake_sweep(root, f"20260101-000000-s-{k:06x}")
    (root / "20260101-000000-s-half").mkdir()  # no sweep.json: not a sweep
    assert find_sweep_dir(tmp_path / "runs", "20260101-000000-s-00000b").name.endswith("00000b")
    with pytest.raises(SweepNotFound, match="matches 12 sweeps") as err:
        find_sweep_dir(tmp_path / "runs", "2026")
    assert str(err.value).count("20260101-") == 10 and "and 2 more" in str(err.value)
    for bad in ("../runs", ".", "", "a/b"):
        with pytest.raises(SweepNotFound, match="not a sweep id"):
            find_sweep_dir(tmp_path / "runs", bad)
    with pytest.raises(SweepNotFound, match="no sweep matches"):
        find_sweep_dir(tmp_path / "runs", "20260101-000000-s-half")


def test_a_sweep_folder_appears_whole_or_not_at_all(tmp_path, monkeypatch):
    import dct.sweep.store as store

    def broken(path, data):
        raise OSError("disk full")

    runs_dir = tmp_path / "runs"
    monkeypatch.setattr(store, "write_json_atomic", broken)
    with pytest.raises(OSError, match="disk full"):
        create_sweep(TINY, runs_dir)
    assert list((runs_dir / "sweeps").iterdir()) == []  # no half-made sweep, no temp folder
    monkeypatch.undo()
    state = create_sweep(TINY, runs_dir)
    assert {p.name for p in state.dir.iterdir()} == {"sweep.json", "sweep.yaml"}
    assert [s.id for s in list_sweeps(runs_dir)] == [state.id] and state.id.startswith(state.data["created"][:4])


# --------------------------------------------------------------------------- running
@pytest.mark.slow
def test_tiny_sweep_runs_four_tagged_cells_locally(tmp_path):
    runs_dir = tmp_path / "runs"
    result = CliRunner().invoke(_app(), ["sweep", str(TINY), "--jobs", "2", "--runs-dir", str(runs_dir), "-q"])
    assert result.exit_code == 0, result.output
    state = open_sweep(runs_dir, "2")  # by unique prefix
    assert state.data["status"] == "done" and state.data["commands"][0].startswith("dct sweep")
    assert "runs: written by local processes into" in result.output and state.data["storage"] == "local"
    assert {c["node"] for c in state.cells} == {socket.gethostname()}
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
        sweep_dir = wait_for(lambda: next((runs_dir / "sweeps").glob("[!.]*/sweep.json"), None), 30, "the sweep")
        wait_for(lambda: _done_cells(sweep_dir) >= 1, 30, "the first cell")
        os.kill(proc.pid, sig)
        code = proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    sweep_id = sweep_dir.parent.name
    # the running cell notices its sweep is gone (or is told to stop) and ends as interrupted
    wait_for(lambda: all(r["status"] != "running" for r in _tagged(runs_dir, sweep_id)), 30, "cells to stop")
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
@pytest.mark.xdist_group("ray")
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (pip install -e .[ray])")
def test_tiny_sweep_through_a_local_ray_with_two_cpus(tmp_path):
    runs_dir = tmp_path / "runs"
    env = {**os.environ, "DCT_RUNS_DIR": str(runs_dir), "RAY_USAGE_STATS_ENABLED": "0"}
    # the timeout guards against a hang, not a speed: Ray starts slowly on a loaded machine
    done = subprocess.run([sys.executable, "-c", CLI, "sweep", str(TINY), "--ray", "local", "--jobs", "2", "-q"],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    (state,) = [open_sweep(runs_dir, p.name) for p in (runs_dir / "sweeps").iterdir()]
    assert state.data["status"] == "done" and state.data["backend"] == "ray:local"
    assert "every Ray node writes directly into" in done.stdout and state.data["storage"] == "shared"
    tagged = _tagged(runs_dir, state.id)
    assert len(tagged) == 4 and all(r["status"] == "done" for r in tagged)
    assert len({r["pid"] for r in tagged}) == 4  # one fresh worker process per cell


@pytest.mark.parametrize(
    ("args", "needle"),
    [(["--ray-storage", "ship"], "--ray-storage needs --ray"),
     (["--ray", "local", "--ray-storage", "s3"], "choose one of auto, ship, shared")],
)  # fmt: skip
def test_ray_storage_is_checked_before_anything_runs(tmp_path, args, needle):
    result = CliRunner().invoke(_app(), ["sweep", str(TINY), "--runs-dir", str(tmp_path / "runs"), *args])
    assert result.exit_code == 2 and needle in result.output
    assert not (tmp_path / "runs" / "sweeps").exists()


def test_run_sweep_with_nothing_left_does_nothing(tmp_path):
    runs_dir = tmp_path / "runs"
    state = create_sweep(TINY, runs_dir)
    for cell in state.cells:
        cell["status"] = "done"
    state.save()
    assert run_sweep(state, runs_dir, jobs=1).data["status"] == "done"
    assert list_runs(runs_dir) == []


# --------------------------------------------------------------------------- runs that come home
def test_a_shipped_folder_is_rebuilt_exactly_from_appends_renames_and_replacements(tmp_path, monkeypatch):
    from dct.sweep import shipping
    from dct.sweep.shipping import FolderSync, ShipError, apply_ops

    monkeypatch.setattr(shipping, "SMALL_BYTES", 32)  # files over 32 bytes count as logs here
    src, dest = tmp_path / "node", tmp_path / "home"
    src.mkdir()
    sync = FolderSync(src)
    (src / "run.json").write_text('{"status": "running"}')
    (src / "log.mcap.partial").write_bytes(b"a" * 40)
    apply_ops(dest, sync.changes())
    with open(src / "log.mcap.partial", "ab") as fh:
        fh.write(b"b" * 5)
    ops = sync.changes()
    assert ops == [("append", "log.mcap.partial", 40, b"bbbbb")]  # only the new bytes travel
    apply_ops(dest, ops)
    os.rename(src / "log.mcap.partial", src / "log.mcap")  # the log finished: a rename, not a copy
    (src / "new.json").write_text('{"status": "done!!!"}')  # same size, maybe the same inode number
    os.replace(src / "new.json", src / "run.json")  # run.json is replaced whole (atomic write)
    ops = sync.changes()
    assert ("rename", "log.mcap.partial", "log.mcap") in ops and not any(op[0] == "append" for op in ops)
    assert ("put", "run.json", b'{"status": "done!!!"}') in ops
    apply_ops(dest, ops)
    assert {p.name: p.read_bytes() for p in dest.iterdir()} == {p.name: p.read_bytes() for p in src.iterdir()}
    (src / "buffer.npz").write_bytes(b"c" * 64)  # a stopped training's replay buffer stays on its node
    assert sync.changes() == []
    with pytest.raises(ShipError, match="outside"):
        apply_ops(dest, [("put", "../escape", b"x")])
    with pytest.raises(ShipError, match="start at"):
        apply_ops(dest, [("append", "log.mcap", 3, b"x")])


class _NodeLost(BaseException):
    """The node under a job went away: nothing more of it reaches the driver."""


class _Uplink:
    """A node's line to the driver; with `cut_after_checkpoint` it goes dead after the first checkpoint
    (shipped home, or on shared storage reported past), as if the machine died right then."""

    def __init__(self, queue: list, cut_after_checkpoint: bool, shared: bool):
        self.queue, self.cut, self.shared, self.dead, self.steps = queue, cut_after_checkpoint, shared, False, 0

    def put(self, event) -> None:
        if self.dead:
            raise _NodeLost
        self.queue.append(event)
        self.steps += event[2] if event[0] == "progress" else 0
        shipped = event[0] == "ship" and not event[4]
        if self.cut and (self.steps > 100 if self.shared else shipped):
            self.dead = True


class _LosingNodeBackend:
    """Runs each job inline as if on a remote node (scratch registry, shipping); the first training it
    runs loses its node right after its first checkpoint came home."""

    def __init__(self):
        self.queue: list = []
        self.submitted: list[dict] = []

    def submit(self, job: dict):
        from dct.sweep.worker import run_job

        self.submitted.append(job)
        first = job["kind"] == "train" and not any(j["kind"] == "train" for j in self.submitted[:-1])
        uplink = _Uplink(self.queue, cut_after_checkpoint=first, shared=job["storage"] == "shared")
        previous = signal.getsignal(signal.SIGTERM)
        try:
            run_job(job, uplink)
            return False
        except _NodeLost:
            return True
        finally:
            signal.signal(signal.SIGTERM, previous)

    def poll(self, timeout_s: float) -> list:
        out, self.queue[:] = list(self.queue), []
        return out

    def finished(self, lost: bool):
        return True, "NodeDiedError: the node is gone" if lost else None, lost

    def cancel(self, handle) -> None: ...

    def kill(self, handle) -> None: ...

    def close(self) -> None: ...

    def cpus(self) -> int:
        return 1


@pytest.mark.slow
@pytest.mark.parametrize(("how", "storage"), [("retried", "ship"), ("resumed", "ship"), ("retried", "shared")])
def test_a_training_whose_node_dies_resumes_from_its_last_checkpoint(tmp_path, monkeypatch, how, storage):
    """retried: the sweep runs it again at once; resumed: no retries left, so the cell fails and
    `dct sweep --resume` (a new driver) takes it up from the staged copy, as after a lost driver;
    shared: the run was written straight into the registry, and the retry resumes that run."""
    from dct.loops.train import load_checkpoint
    from dct.registry import find_run
    from dct.sweep import runner
    from dct.sweep.node import SCRATCH_ENV

    monkeypatch.setenv(SCRATCH_ENV, str(tmp_path / "node"))
    backend = _LosingNodeBackend()
    monkeypatch.setattr(runner, "RayBackend", lambda address, jobs: backend)
    sweep = _write(tmp_path / "learn.yaml", f"name: learn\nbase: {REPO / 'recipes' / 'quickstart.yaml'}\n"
                   "axes: {seed: [0]}\nset: {train.total_steps: 200, train.warmup_steps: 64, train.batch_size: 32,"
                   " sim.envs: 2, leader.window_steps: 50, record.checkpoint_every_steps: 100,"
                   " eval.profiles: [i80_0400_veh2139], eval.splits: [], leader.synthetic.count: 2}\n")  # fmt: skip
    runs = tmp_path / "runs"
    state = create_sweep(sweep, runs)
    options = {"ray_address": "cluster", "storage": storage}
    state = run_sweep(state, runs, retries=1 if how == "retried" else 0, **options)
    if how == "resumed":
        (group,) = state.groups.values()
        assert state.data["status"] == "failed" and group["train_status"] == "failed"
        assert (state.dir / "incoming" / group["train_run"]).is_dir()  # its last shipped state, kept
        state = run_sweep(open_sweep(runs, state.id), runs, retries=0, **options)

    (group,) = state.groups.values()
    assert state.data["status"] == "done" and group["train_status"] == "done"
    assert len(group["attempts"] if how == "retried" else []) == (1 if how == "retried" else 0)
    second = [j for j in backend.submitted if j["kind"] == "train"][1]
    assert second["resume_run"] == group["train_run"]  # the second attempt took the run it had shipped
    run = find_run(runs, group["train_run"])
    assert run.info["status"] == "done" and run.info["resumed_from_step"] == 100
    assert run.info["env_steps"] == 200 and load_checkpoint(run)[0] == 200
    (cell,) = state.cells
    assert cell["status"] == "done" and find_run(runs, cell["run"]).info["parent"] == run.id
    if storage == "ship":  # the evaluation took the policy, not the whole training log
        evaluation = next(j for j in backend.submitted if j["kind"] == "eval")
        carried = sum(len(op[-1]) for op in evaluation["inputs"]["runs"][run.id] if isinstance(op[-1], bytes))
        assert carried < sum(p.stat().st_size for p in run.log_segments()) / 2
    assert not (state.dir / "incoming").exists()  # a finished sweep keeps no staged copies
    # the nodes' scratch folders are gone once their cells ended (the lost attempt's stays on its dead node)
    assert len(list((tmp_path / "node").iterdir())) == 1


@pytest.mark.parametrize("storage", ["ship", "shared"])
def test_a_user_leader_csv_travels_with_a_ray_cell(tmp_path, monkeypatch, storage):
    import queue

    from dct.data.leaders import resolve_profile
    from dct.sweep.home import RunsHome
    from dct.sweep.node import SCRATCH_ENV, NodeHome

    monkeypatch.setenv(SCRATCH_ENV, str(tmp_path / "node"))
    csv = tmp_path / "mine.csv"
    csv.write_bytes((REPO / "dct" / "data" / "ngsim" / "i80_0400_veh2139.csv").read_bytes())
    runs = tmp_path / "runs"
    state = create_sweep(TINY, runs, [f"eval.profiles=[{csv}]"])
    job = {"id": "eval:x", "kind": "eval", "storage": storage, "sweep_dir": str(state.dir),
           "runs_dir": str(runs), "recipe": state.recipes(state.cells[0]["key"])[1]}  # fmt: skip
    payload = RunsHome(state.dir, runs, ship=storage == "ship").payload(job)
    original = csv.read_bytes()
    csv.unlink()  # the node cannot see the driver's file
    home = NodeHome(payload, queue.Queue(), "eval:x#1")
    (local,) = home.job["recipe"]["eval"]["profiles"]
    assert local != str(csv) and Path(local).read_bytes() == original
    recipe = recipe_from_dict(home.job["recipe"])
    assert resolve_profile(local, recipe.leader, 0.1).name == "mine"  # named as on the driver
    assert (home.job["runs_dir"] == str(runs)) == (storage == "shared")
    # a training's node copy goes with the scratch folder: it would keep its replay buffer for nobody
    assert home.job.get("buffer_on_stop", True) == (storage == "shared")
    home.finish()
    assert not list((tmp_path / "node").iterdir())


def test_a_finished_trainings_cells_are_evaluated_before_the_next_training_starts(tmp_path):
    from dct.sweep.scheduler import Scheduler

    base = _write(tmp_path / "b.yaml", "name: b\nalgo: {name: dct-marl}\nsim: {backend: numpy}\n")
    sweep = _write(tmp_path / "s.yaml", f"name: s\nbase: {base.name}\naxes: {{algo: [dct-marl, path-cacc], seed: [0, 1, 2]}}\n")
    runs_dir = tmp_path / "runs"
    state = create_sweep(sweep, runs_dir)
    run = create_run(runs_dir, "s-dct-marl", 0, "train", "x", "x")
    run.finish("done")
    state.groups["algo=dct-marl,seed=0"].update(train_run=run.id, train_status="done")  # seed 0 trained

    class Backend:
        submitted: list[str] = []

        def submit(self, job):
            self.submitted.append(job["id"])
            return job["id"]

    class Quiet:
        def __getattr__(self, name):
            return lambda *args, **kwargs: None

    scheduler = Scheduler(state, runs_dir, Backend(), 3, Quiet(), 1)
    scheduler._dispatch()
    # seed 0's evaluation first, then the trainings still to start, the classical cells last
    assert Backend.submitted == ["eval:algo=dct-marl,seed=0", "train:algo=dct-marl,seed=1", "train:algo=dct-marl,seed=2"]


def test_no_train_runs_only_the_cells_that_need_no_training_and_resume_runs_the_rest(tmp_path):
    from dct.sweep.jobs import pending_jobs

    base = _write(tmp_path / "b.yaml", "name: b\nalgo: {name: dct-marl}\nsim: {backend: numpy, envs: 1}\n"
                  "leader: {window_steps: 30}\neval: {profiles: [i80_0400_veh2139], seeds: [0]}\n")  # fmt: skip
    sweep = _write(tmp_path / "s.yaml", f"name: s\nbase: {base.name}\naxes: {{algo: [dct-marl, path-cacc], seed: [0, 1]}}\n")
    runs_dir = tmp_path / "runs"
    result = CliRunner().invoke(_app(), ["sweep", str(sweep), "--no-train", "--jobs", "1", "-q",
                                         "--runs-dir", str(runs_dir)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "trainings left: dct sweep --resume" in result.output
    state = open_sweep(runs_dir, "2")
    assert state.data["status"] == "training-pending" and "--no-train" in state.data["commands"][0]
    status = {c["key"]: c["status"] for c in state.cells}
    assert status == {"algo=dct-marl,seed=0": "pending", "algo=dct-marl,seed=1": "pending",
                      "algo=path-cacc,seed=0": "done", "algo=path-cacc,seed=1": "done"}  # fmt: skip
    assert all(r["kind"] == "eval" for r in list_runs(runs_dir))  # nothing trained
    assert all(g["train_status"] == "pending" for g in state.groups.values() if g["learning"])
    # a learner whose training is done is evaluated by a --no-train run too; the others wait
    run = create_run(runs_dir, "s-dct-marl", 0, "train", "x", "x")
    run.finish("done")
    state.groups["algo=dct-marl,seed=0"].update(train_run=run.id, train_status="done")
    jobs = pending_jobs(state, runs_dir, 1, 1, train=False)
    assert [j["id"] for j in jobs] == ["eval:algo=dct-marl,seed=0"]
    assert [j["id"] for j in pending_jobs(state, runs_dir, 1, 1)] == ["train:algo=dct-marl,seed=1",
                                                                     "eval:algo=dct-marl,seed=0", "eval:algo=dct-marl,seed=1"]  # fmt: skip
