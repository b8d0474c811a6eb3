"""Issue 12: no traceback for any input, one writer per run, damaged logs and NaN physics said out loud.

Each failure class the probe found is reproduced here against the CLI (in process) or the library."""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from dct import registry
from dct.core.errors import DctError, PhysicsDiverged
from dct.core.recipe import load_recipe
from dct.core.step_arrays import first_nonfinite, raise_if_diverged
from dct.loops.evaluate import evaluate
from dct.record.writer import McapRecorder
from dct.registry import RunLocked, acquire_run_lock, create_run, find_run, list_runs, lock_state
from tests.helpers import CACC, SMALL, copy_run, refused, registry_is_whole, run_cli, wait_for

TINY_TRAIN = [
    "--set", "train.warmup_steps=64", "--set", "train.batch_size=32", "--set", "sim.envs=2",
    "--set", "leader.window_steps=50", "--set", "record.checkpoint_every_steps=100",
    "--set", "eval.profiles=[i80_0400_veh2139]", "--set", "leader.synthetic.count=2",
]  # fmt: skip


def cut_inside_second_episode(log: Path) -> None:
    """Truncate the log where its first episode is whole and its second a fragment (the probe's 50 % cut)."""
    from dct.analysis.episodes import episodes_from_run

    data = log.read_bytes()
    for percent in range(80, 20, -2):
        log.write_bytes(data[: len(data) * percent // 100])
        traces = episodes_from_run(log.parent, ())
        if [t.finished for t in traces] == [True, False]:
            return
    raise AssertionError("no cut leaves one whole episode and one fragment")


# --------------------------------------------------------------------------- 1. one writer per run
@pytest.mark.slow  # seconds: kept out of the fast subset
def test_a_second_writer_is_refused_naming_the_live_pid_and_the_lock_decides_running_or_stale(tmp_path) -> None:
    run = create_run(tmp_path, "quick", 1, "train", "name: quick\n", "resolved\n", locked=True)
    assert lock_state(run.dir) is True and run.status == "running"
    with pytest.raises(RunLocked, match=f"pid {os.getpid()}"):
        acquire_run_lock(run.dir)
    with pytest.raises(RunLocked):
        find_run(tmp_path, run.id).claim()
    run.release()
    # the writer is gone but run.json still says running: stale at once, not after 60 s
    assert lock_state(run.dir) is False and find_run(tmp_path, run.id).status == "stale"
    assert list_runs(tmp_path)[0]["status"] == "stale"
    again = find_run(tmp_path, run.id)
    again.claim()
    again.start_writing()
    assert again.info["pid"] == os.getpid() and again.info["started"] and again.status == "running"
    again.finish("interrupted")
    assert lock_state(run.dir) is False and find_run(tmp_path, run.id).status == "interrupted"


def test_the_lock_file_is_never_followed_through_a_symlink(tmp_path) -> None:
    run = create_run(tmp_path, "quick", 1, "eval", "name: quick\n", "resolved\n")
    target = tmp_path / "elsewhere"
    target.write_text("keep")
    (run.dir / registry.LOCK_FILE).symlink_to(target)
    with pytest.raises(DctError, match="symlink"):
        acquire_run_lock(run.dir)
    assert target.read_text() == "keep"


def _start_training(runs_dir: Path, max_steps: int) -> subprocess.Popen:
    env = {**os.environ, "DCT_RUNS_DIR": str(runs_dir)}
    return subprocess.Popen(
        [sys.executable, "-m", "dct.cli.main", "train", "recipes/quickstart.yaml", *TINY_TRAIN,
         "--max-steps", str(max_steps), "-q"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _locked_run(runs_dir: Path):
    rows = list_runs(runs_dir)
    return find_run(runs_dir, rows[0]["id"]) if rows and lock_state(runs_dir / rows[0]["id"]) else None


@pytest.mark.slow
def test_a_second_resume_of_a_live_run_is_refused_while_the_first_finishes_intact(tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    first = _start_training(runs_dir, 400)
    try:
        wait_for(lambda: _locked_run(runs_dir), 120, "the training to hold its run's lock")
        os.kill(first.pid, signal.SIGSTOP)  # hold the first writer mid-run: the race is not left to timing
        try:
            run = _locked_run(runs_dir)
            assert run is not None and run.status == "running"
            err = refused("train", "--resume", run.id, "--max-steps", "400", "--runs-dir", runs_dir,
                          match=f"pid {first.pid}")  # fmt: skip
            assert "being written" in err
        finally:
            os.kill(first.pid, signal.SIGCONT)
        assert first.wait(timeout=300) == 0, first.stderr.read()
    finally:
        first.kill()
    run = find_run(runs_dir, run.id)
    assert run.info["status"] == "done" and run.info["env_steps"] == 400 and run.info["pid"] == first.pid
    assert [p.name for p in run.log_segments()] == ["log.mcap"]  # the refused resume wrote no segment
    from dct.record.checkpoint import load_checkpoint
    from dct.record.reader import read_run_logs

    logs = read_run_logs(run.dir, topics=())
    assert logs.complete and load_checkpoint(run)[0] == 400
    names = [n for n in logs.attachments if n.startswith("checkpoint-")]
    assert sorted(names) == ["checkpoint-100.pt", "checkpoint-200.pt", "checkpoint-300.pt", "checkpoint-400.pt"]
    # a resume of the finished run is refused and adds nothing
    refused("train", "--resume", run.id, "--max-steps", "400", "--runs-dir", runs_dir, match="nothing to resume")
    assert [p.name for p in run.log_segments()] == ["log.mcap"] and find_run(runs_dir, run.id).info["status"] == "done"
    registry_is_whole(runs_dir)


@pytest.mark.slow
def test_a_run_sigkilled_in_its_first_seconds_is_stale_at_once(tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    proc = _start_training(runs_dir, 100_000)
    try:
        wait_for(lambda: _locked_run(runs_dir), 120, "the training to hold its run's lock")
        run = _locked_run(runs_dir)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()
    assert find_run(runs_dir, run.id).status == "stale" and list_runs(runs_dir)[0]["status"] == "stale"


def test_train_refuses_max_steps_below_one(runs_dir) -> None:
    for bad in ("0", "-5"):
        refused("train", "recipes/quickstart.yaml", *TINY_TRAIN, "--max-steps", bad, match="--max-steps")
    assert not runs_dir.exists() or not list(runs_dir.iterdir())


# --------------------------------------------------------------------------- 2. damaged logs said out loud
def test_a_log_cut_in_half_is_analysed_with_one_warning_and_without_its_fragment(eval_run, tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    run_dir = copy_run(eval_run, runs_dir)
    assert run_cli("compare", run_dir.name, "--runs-dir", runs_dir).stderr.strip() == ""  # intact: no warning
    cut_inside_second_episode(run_dir / "log.mcap")
    res = run_cli("compare", run_dir.name, "--runs-dir", runs_dir)
    warnings = [line for line in res.stderr.splitlines() if line.strip()]
    assert res.exit_code == 0 and len(warnings) == 1 and warnings[0].startswith("warning: ")
    text = " ".join(res.stderr.split())
    assert "bytes unreadable" in text and "1 unfinished episode(s) left out" in text
    from dct.analysis.loaders import load_traces

    traces, damage = load_traces(find_run(runs_dir, run_dir.name), topics=())
    assert len(traces) == 1 and all(t.finished for t in traces) and damage.fragments == 1
    assert damage.bytes_unread > 0 and damage.as_dict()["fragments_included"] is False
    with_partial, _ = load_traces(find_run(runs_dir, run_dir.name), topics=(), include_partial=True)
    assert len(with_partial) == 2 and with_partial[1].n_steps < 100
    assert "counted" in " ".join(run_cli("compare", run_dir.name, "--include-partial", "--runs-dir", runs_dir).stderr.split())
    res = run_cli("heatmap", run_dir.name, "--runs-dir", runs_dir)
    assert res.exit_code == 0 and len([ln for ln in res.stderr.splitlines() if ln.strip()]) == 1


def test_metrics_json_records_log_damage_and_the_checkpoint(eval_run) -> None:
    metrics = json.loads((eval_run / "metrics.json").read_text())
    assert metrics["log_damage"] is None and metrics["checkpoint"] is None and metrics["episodes"] == 2
    assert all(isinstance(reason, str) for reason in metrics["undefined"].values())
    from dct.loops.evaluate import write_metrics

    run = find_run(eval_run.parent, eval_run.name)
    copy = eval_run.parent.parent / "metrics-copy"
    shutil.rmtree(copy, ignore_errors=True)
    damaged = find_run(copy, copy_run(eval_run, copy).name)
    cut_inside_second_episode(damaged.log_path)
    written = write_metrics(damaged, load_recipe(run.dir / "resolved.yaml"))
    assert written["episodes"] == 1 and written["log_damage"]["fragments"] == 1
    assert json.loads((damaged.dir / "metrics.json").read_text())["log_damage"]["bytes_unread"] > 0


def test_show_warns_about_metrics_of_a_damaged_log_and_refuses_a_truncated_metrics_json(eval_run, tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    run_dir = copy_run(eval_run, runs_dir)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    metrics["log_damage"] = {"bytes_unread": 123, "fragments": 1, "fragments_included": False}
    (run_dir / "metrics.json").write_text(json.dumps(metrics))
    res = run_cli("show", run_dir.name, "--runs-dir", runs_dir)
    assert res.exit_code == 0 and "123 bytes unreadable" in " ".join(res.stderr.split())
    text = (run_dir / "metrics.json").read_text()
    (run_dir / "metrics.json").write_text(text[: len(text) // 2])
    refused("show", run_dir.name, "--runs-dir", runs_dir, match="metrics.json is damaged")


# --------------------------------------------------------------------------- 3. impossible physics refused
@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("platoon.headway_s=.inf", "platoon.headway_s"),
        ("platoon.length_m=.inf", "platoon.length_m"),
        ("platoon.standstill_m=.inf", "platoon.standstill_m"),
        ("platoon.tau_s=.inf", "platoon.tau_s"),
        ("platoon.tau_s=1e-9", "tau_s"),
        ("platoon.headway_s=-1", "platoon.headway_s"),
        ("platoon.length_m=0", "platoon.length_m"),
        ("algo.omega_n=.inf", "algo.omega_n: Input should be a finite number"),
        ("algo.omega_n=.nan", "algo.omega_n: Input should be a finite number"),
        ("algo.omega_n=1e200", "algo.omega_n: Input should be less than or equal to 100"),
        ("leader.synthetic.mean_speed_mps=.inf", "mean_speed_mps"),
        ("leader.synthetic.wave_period_s=[0, 10]", "wave_period_s"),
        ("leader.synthetic.wave_period_s=[-5, 10]", "wave_period_s"),
        ("leader.synthetic.wave_period_s=[20, 10]", "wave_period_s"),
        ("channel.max_age_ms=.inf", "channel.max_age_ms"),
        ("channel.abstract.delay.high_ms=.inf", "high_ms"),
        ("seed=12345678901234567890123", "seed"),
        ("leader.synthetic.duration_s=1e9", "duration_s"),
        ("leader.synthetic.count=100000000", "count"),
    ],
)
def test_impossible_or_unbounded_recipe_values_are_refused(override, match) -> None:
    err = refused("recipe", "check", CACC, "--set", "leader.source=mixed", "--set", override, match=match)
    assert "does not use" not in err  # refused for its value, not as a field the method lacks


def test_synthetic_samples_are_bounded_together() -> None:
    refused("recipe", "check", CACC, "--set", "leader.source=synthetic",
            "--set", "leader.synthetic.count=1000", "--set", "leader.synthetic.duration_s=80000",
            match="at most 2,000,000")  # fmt: skip


def test_first_nonfinite_names_env_episode_step_and_vehicle(eval_run) -> None:
    from dct.loops.env import VecPlatoonEnv
    from dct.loops.evaluate import eval_batches

    recipe = load_recipe(eval_run / "resolved.yaml")
    env = VecPlatoonEnv(recipe, n_envs=1, seed=0)
    env.reset(eval_batches(recipe)[0].specs[:1])
    n = recipe.platoon.n_vehicles
    result = env.step(np.zeros((1, n - 1)), np.zeros((1, n, n)))
    assert first_nonfinite(result.arrays) is None
    bad = result.arrays.speed_mps.copy()
    bad[0, 3] = np.nan
    from dataclasses import replace

    where = first_nonfinite(replace(result.arrays, speed_mps=bad))
    assert where.startswith("env 0 episode 0 step 1: vehicle 3 speed_mps = nan")
    # train and eval raise with it, eval adding its context
    raise_if_diverged(result.arrays, "seed 3")  # finite: nothing to say
    with pytest.raises(PhysicsDiverged) as info:
        raise_if_diverged(replace(result.arrays, speed_mps=bad), "seed 3")
    assert str(info.value) == f"the simulation diverged at {where} (seed 3): the episode stopped there"
    with pytest.raises(PhysicsDiverged, match=r"= nan: the episode stopped there$"):
        raise_if_diverged(replace(result.arrays, speed_mps=bad))


class _NanController:
    """A controller whose commands go NaN at its 5th call (what ω_n = inf did to followers)."""

    def __init__(self):
        self.calls = 0

    def reset(self, n_envs, n_vehicles, env_mask=None):
        self.n = n_vehicles

    def act(self, obs):
        self.calls += 1
        command = np.zeros((obs.n_envs, self.n - 1))  # followers 1 .. N-1
        if self.calls >= 5:
            command[:, 1] = np.nan  # vehicle 2
        return command, np.zeros((obs.n_envs, self.n, self.n))


def test_finite_but_extreme_gains_end_as_a_failed_run_not_a_result(runs_dir) -> None:
    err = refused("eval", CACC, *SMALL, "--set", "algo=acc", "--set", "algo.kp=1e308", "--set", "algo.kv=-1e308",
                  "-q", match="diverged")  # fmt: skip
    assert "vehicle" in err and "step" in err
    (row,) = list_runs(runs_dir)
    assert row["status"] == "failed" and "diverged" in row["error"]


def test_non_finite_physics_stops_the_episode_and_fails_the_run_with_step_and_vehicle(eval_run, tmp_path) -> None:
    recipe = load_recipe(eval_run / "resolved.yaml")
    with pytest.raises(PhysicsDiverged, match=r"step \d+: vehicle 2 \w+ = nan"):
        evaluate(recipe, tmp_path, _NanController())
    (row,) = list_runs(tmp_path)
    assert row["status"] == "failed" and "vehicle 2" in row["error"]
    assert not (tmp_path / row["id"] / "metrics.json").exists()  # no NaN metrics passed off as a result
    assert lock_state(tmp_path / row["id"]) is False


def test_non_finite_physics_in_training_fails_the_run_with_step_and_vehicle(tmp_path, monkeypatch) -> None:
    import dct.agents.learner
    from dct.loops.train import train

    build = dct.agents.learner.make_learner

    def nan_from_the_5th_warmup_step(recipe, n_envs):
        learner, calls = build(recipe, n_envs), [0]
        random_act = learner.random_act

        def act(obs):
            calls[0] += 1
            command, adjacency, extras = random_act(obs)
            if calls[0] >= 5:
                command[:, 1] = np.nan  # vehicle 2
            return command, adjacency, extras

        learner.random_act = act
        return learner

    monkeypatch.setattr(dct.agents.learner, "make_learner", nan_from_the_5th_warmup_step)
    recipe = load_recipe("recipes/quickstart.yaml", [a for a in TINY_TRAIN if a != "--set"])
    with pytest.raises(PhysicsDiverged, match=r"^the simulation diverged at env \d episode 0 step 5: vehicle 2 "):
        train(recipe, tmp_path, max_steps=200)
    (row,) = list_runs(tmp_path)
    assert row["status"] == "failed" and "vehicle 2" in row["error"]


# --------------------------------------------------------------------------- 4. one red line, exit 2
def _binary_file(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def test_binary_and_latin1_recipes_are_one_red_line(tmp_path) -> None:
    refused("recipe", "check", _binary_file(tmp_path / "bin.yaml", b"\x89PNG\x00\xff\xfe"), match="not UTF-8")
    latin = _binary_file(tmp_path / "latin.yaml", "name: caf\xe9\n".encode("latin-1"))
    refused("recipe", "check", latin, match="not UTF-8")
    refused("eval", latin, match="not UTF-8")


def test_a_binary_resolved_yaml_is_one_red_line(eval_run, tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    run_dir = copy_run(eval_run, runs_dir)
    _binary_file(run_dir / "resolved.yaml", b"\xff\xfe\x00binary")
    refused("eval", "--run", run_dir.name, "--runs-dir", runs_dir, match="not UTF-8")


def test_messages_are_printed_as_text_not_markup(tmp_path) -> None:
    refused("recipe", "check", tmp_path / "a[red]b[/red].yaml", match="a[red]b[/red].yaml")
    refused("recipe", "check", "recipes/demo/dwoc.yaml", "--set", "name=Bad Name", match="[a-z0-9][a-z0-9_.-]{0,63}")


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"\x00\x01\xff\xfe binary", "not UTF-8"),
        (b"t_s,speed_mps,accel_mps2\n0,1,0\n0.1,1,abc\n0.2,1,0\n", "non-numeric"),
        (b"t_s,speed_mps\n0,1\n0.1,1\nnan,1\n", "not finite"),
        (b"t_s,speed_mps\n0,1\n0.1,1\n1e12,1\n", "a leader profile is at most"),
        (b"t_s,speed_mps\n0,1\n0.1,inf\n", "not finite"),
        (b'"unclosed\n', "expected columns"),
    ],
)
def test_bad_leader_csvs_are_one_red_line(tmp_path, runs_dir, content, match) -> None:
    csv = _binary_file(tmp_path / "leader.csv", content)
    refused("eval", CACC, "--set", f"eval.profiles=[{csv}]", match=match)
    registry_is_whole(runs_dir)


def test_run_ids_too_long_or_not_plain_are_refused(runs_dir) -> None:
    refused("show", "a" * 300, match="at most 255")
    refused("show", "../etc", match="not a run id")


def test_runs_dir_that_cannot_hold_runs_is_one_red_line(tmp_path) -> None:
    a_file = _binary_file(tmp_path / "file", b"x")
    for bad in (a_file, Path("/proc/dct-runs"), a_file / "below"):
        refused("eval", CACC, *SMALL, "--runs-dir", bad, match="cannot hold runs")  # before any progress bar
        refused("train", "recipes/quickstart.yaml", "--runs-dir", bad, match="cannot hold runs")
    refused("heatmap", "x", "--runs-dir", a_file, match="is not a folder")  # a file is no registry, not an empty one


def test_out_under_proc_is_one_red_line(eval_run, tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    run_dir = copy_run(eval_run, runs_dir)
    refused("heatmap", run_dir.name, "--out", "/proc/dct/heatmap.png", "--runs-dir", runs_dir, match="cannot")
    refused("compare", run_dir.name, "--out", "/proc/dct", "--runs-dir", runs_dir, match="cannot")


def test_one_bad_run_json_shows_that_run_corrupt_and_the_others_whole(eval_run, tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    good = copy_run(eval_run, runs_dir)
    bad = runs_dir / "20260101-000000-bad-s0-abcdef"
    shutil.copytree(good, bad)
    info = json.loads((good / "run.json").read_text())
    (bad / "run.json").write_text(json.dumps({**info, "id": bad.name, "pid": "abc"}))
    garbage = runs_dir / "20260101-000000-junk-s0-abcdef"
    shutil.copytree(good, garbage)
    (garbage / "run.json").write_bytes(b"\xff{not json")
    res = run_cli("runs", "--json", "--runs-dir", runs_dir)
    rows = {r["id"]: r for r in json.loads(res.stdout)}
    assert rows[good.name]["status"] == "done"
    assert rows[bad.name]["status"] == "corrupt" and "pid" in rows[bad.name]["error"]
    assert rows[garbage.name]["status"] == "corrupt"
    res = run_cli("runs", "--runs-dir", runs_dir)
    assert res.exit_code == 0 and good.name in res.stdout and "corrupt" in res.stdout
    refused("show", bad.name, "--runs-dir", runs_dir, match="is corrupt")
    assert run_cli("show", good.name, "--runs-dir", runs_dir).exit_code == 0


def _train_like_run(tmp_path: Path, attachments: dict[str, bytes]):
    """A finished registry train run whose log holds exactly these attachments."""
    run = create_run(tmp_path, "dct", 0, "train", "x\n", "x\n")
    rec = McapRecorder(run.log_path, {"id": run.id})
    for name, data in attachments.items():
        rec.attach(name, data, 0)
    rec.close()
    run.update(env_steps=100)
    run.finish("done")
    return run


def _torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def test_checkpoint_attachments_that_are_not_dct_checkpoints_are_refused(tmp_path) -> None:
    from dct.core.errors import CheckpointError
    from dct.record.checkpoint import load_checkpoint

    good = _torch_bytes({"learner": {}, "meta": {"env_steps": 100, "log_ns": 1}})
    run = _train_like_run(tmp_path, {"checkpoint-abc.pt": b"junk", "checkpoint-100.pt": good})
    assert load_checkpoint(run)[0] == 100  # checkpoint-abc.pt is not a checkpoint name
    keyless = _train_like_run(tmp_path / "k", {"checkpoint-100.pt": _torch_bytes({"x": 1})})
    with pytest.raises(CheckpointError, match="not a dct checkpoint"):
        load_checkpoint(keyless)

    class Hostile:
        def __reduce__(self):
            return (print, ("pwned",))

    hostile = _train_like_run(tmp_path / "h", {"checkpoint-100.pt": _torch_bytes(Hostile())})
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(hostile)
    assert "weights_only" not in str(info.value) and "refuses to unpickle" in str(info.value)


def test_a_damaged_newest_checkpoint_is_refused_unless_another_is_named(tmp_path) -> None:
    from dct.core.errors import CheckpointError
    from dct.record.checkpoint import load_checkpoint

    ok = _torch_bytes({"learner": {}, "meta": {"env_steps": 50, "log_ns": 1}})
    run_dir = _train_like_run(tmp_path, {"checkpoint-50.pt": ok, "checkpoint-100.pt": ok}).dir
    log = run_dir / "log.mcap"
    data = log.read_bytes()
    log.write_bytes(data[: data.find(b"checkpoint-100.pt") + 40])  # cut inside the newest attachment
    run = find_run(tmp_path, run_dir.name)
    with pytest.raises(CheckpointError, match=r"newest checkpoint \(checkpoint-100.pt\) is missing or damaged"):
        load_checkpoint(run)
    assert load_checkpoint(run, 50)[0] == 50


# --------------------------------------------------------------------------- 5. symlinks
def test_a_run_folder_linked_out_of_the_registry_is_refused(eval_run, tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    runs_dir.mkdir()
    outside = copy_run(eval_run, tmp_path / "outside")
    (runs_dir / outside.name).symlink_to(outside, target_is_directory=True)
    refused("show", outside.name, "--runs-dir", runs_dir, match="leaves the registry")
    refused("heatmap", outside.name, "--runs-dir", runs_dir, match="leaves the registry")
    rows = json.loads(run_cli("runs", "--json", "--runs-dir", runs_dir).stdout)
    assert [(r["id"], r["status"]) for r in rows] == [(outside.name, "corrupt")]


def test_outputs_replace_a_symlink_instead_of_writing_through_it(eval_run, tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    run_dir = copy_run(eval_run, runs_dir)
    target = _binary_file(tmp_path / "precious.txt", b"keep me")
    (run_dir / "figures").mkdir()
    (run_dir / "figures" / "heatmap.png").symlink_to(target)
    assert run_cli("heatmap", run_dir.name, "--runs-dir", runs_dir).exit_code == 0
    png = run_dir / "figures" / "heatmap.png"
    assert target.read_bytes() == b"keep me" and not png.is_symlink() and png.read_bytes()[:4] == b"\x89PNG"


# --------------------------------------------------------------------------- 6. the small ones
def test_an_empty_dct_runs_dir_means_runs_in_the_current_folder(eval_run, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    copy_run(eval_run, tmp_path / "runs")
    rows = json.loads(run_cli("runs", "--json", env={"DCT_RUNS_DIR": ""}).stdout)
    assert [r["id"] for r in rows] == [eval_run.name]
    monkeypatch.setenv("DCT_RUNS_DIR", "")
    assert registry.default_runs_dir() == Path("runs")


@pytest.mark.slow
def test_the_loop_beats_and_the_last_checkpoint_is_attached_once(runs_dir, monkeypatch) -> None:
    import dct.registry.lifecycle
    from dct.record.reader import read_log

    beats = []
    update = registry.Run.update

    def spy(self, **fields):
        if "heartbeat" in fields and fields.get("status") is None:
            beats.append(fields)
        update(self, **fields)

    monkeypatch.setattr(dct.registry.lifecycle, "HEARTBEAT_S", -1.0)  # every step: the test need not wait 10 s
    monkeypatch.setattr(registry.Run, "update", spy)
    run_cli("train", "recipes/quickstart.yaml", *TINY_TRAIN, "--max-steps", "200", "-q")
    steps = [b["env_steps"] for b in beats if "env_steps" in b]
    assert steps[:3] == [2, 4, 6] and steps[-1] == 200  # the loop's heartbeat carries its progress
    (row,) = list_runs(runs_dir)
    from mcap.reader import make_reader

    with open(runs_dir / row["id"] / "log.mcap", "rb") as fh:
        names = [a.name for a in make_reader(fh).iter_attachments()]
    assert names.count("checkpoint-200.pt") == 1 and names.count("checkpoint-100.pt") == 1
    assert read_log(runs_dir / row["id"] / "log.mcap", topics=()).complete
