"""`dct train` end to end: a short run, checkpoints in the log, resume, SIGINT, then `dct eval --run`."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from dct.analysis.episodes import episodes_from_run
from dct.analysis.loaders import describe_resumes, resume_history
from dct.policies.export import export_policy
from dct.record.checkpoint import load_checkpoint
from dct.record.reader import read_run_logs
from dct.registry import find_run, list_runs
from tests.helpers import wait_for
from tests.test_cli import dct

TINY = [
    "--set", "train.warmup_steps=64", "--set", "train.batch_size=32", "--set", "sim.envs=2",
    "--set", "leader.window_steps=50", "--set", "record.checkpoint_every_steps=100",
    "--set", "eval.profiles=[i80_0400_veh2139]", "--set", "leader.synthetic.count=2",
    "--set", "algo.hidden=16",  # small nets: a quarter less CPU a run; no test here reads their width
]


@pytest.mark.slow
def test_train_checkpoint_resume_and_eval(runs_dir):
    dct("train", "recipes/quickstart.yaml", *TINY, "--max-steps", "200", "-q")
    run = find_run(runs_dir, list_runs(runs_dir, kind="train")[0]["id"])
    assert run.info["status"] == "done" and run.info["env_steps"] == 200
    log = read_run_logs(run.dir)
    names = sorted(n for n in log.attachments if n.startswith("checkpoint-"))
    assert names == ["checkpoint-100.pt", "checkpoint-200.pt"]
    # a plain state_dict that loads with weights_only=True
    step, ckpt = load_checkpoint(run)
    assert step == 200 and ckpt["meta"]["env_steps"] == 200
    assert any(isinstance(v, torch.Tensor) for v in _leaves(ckpt["learner"]))
    assert log.messages["/train/episode"] and log.messages["/train/update"]
    update = log.topic("/train/update")[-1]
    assert {"critic", "actor", "entropy"} <= set(update["losses"]) and "alpha" not in update["losses"]
    assert update["alpha"] > 0 and update["grad_norms"]["critic"] > 0
    first_episodes = len(episodes_from_run(run.dir, ()))
    assert (run.dir / "buffer.npz").is_file()  # stopped short of train.total_steps: its transitions stay

    # resume: the step count continues in a new log segment that analysis reads with the first
    dct("train", "--resume", run.id, "--max-steps", "400", "-q")
    run = find_run(runs_dir, run.id)
    assert run.info["env_steps"] == 400 and run.info["status"] == "done"
    assert run.info["resumes"] == [{"from_step": 200, "buffer_rows": 200}]  # a row per env step: all it had
    assert describe_resumes(resume_history(run)) == ", resumed 1× (from 200 env steps with 200 buffered transitions)"
    shipped = export_policy(run, "resumed-once", runs_dir, to_dir=runs_dir.parent / "shelf")  # the policy says so too
    assert shipped.meta["training"]["resumes"] == [{"from_step": 200, "buffer_rows": 200}]
    assert (run.dir / "log-001.mcap").is_file()
    assert load_checkpoint(run)[0] == 400
    assert len(episodes_from_run(run.dir, ())) > first_episodes

    # learning curves from /train/episode of both segments, under the user's label
    png = runs_dir / "curves.png"
    res = dct("curves", run.id, "--label", "mine", "--out", str(png))
    assert res.output.startswith("mine: ") and png.stat().st_size > 0
    dct("curves", run.id, "--label", "a", "--label", "b", code=2)
    dct("curves", run.id)  # default: the run's own figures/
    assert (run.dir / "figures" / "reward-curves.png").stat().st_size > 0

    # deterministic evaluation of the trained policy -> a new eval run whose adjacency is the gate's
    dct("eval", "--run", run.id[:24], "--set", "leader.window_steps=50", "-q")
    ev = [r for r in list_runs(runs_dir, kind="eval") if r["parent"] == run.id]
    assert len(ev) == 1
    metrics = json.loads((runs_dir / ev[0]["id"] / "metrics.json").read_text())
    assert metrics["episodes"] == 1
    assert metrics["checkpoint"] == 400 and ev[0]["checkpoint"] == 400  # the checkpoint the eval used
    dct("heatmap", ev[0]["id"])

    # a run resumed by a dct that kept no `resumes` keeps that resume when resumed again
    del run.info["resumes"]
    run.update()
    dct("train", "--resume", run.id, "--max-steps", "500", "-q")
    history = find_run(runs_dir, run.id).info["resumes"]
    assert [(r["from_step"], r["buffer_rows"]) for r in history] == [(200, 0), (400, 400)]


@pytest.mark.slow
def test_lr_decay_follows_the_recipe_budget_across_a_resume(runs_dir):
    from dct.agents.schedule import lr_scale

    decay = ["--set", "train.lr_final_fraction=0.1", "--set", "train.total_steps=400"]
    dct("train", "recipes/quickstart.yaml", *TINY, *decay, "--max-steps", "200", "-q")
    run = find_run(runs_dir, list_runs(runs_dir, kind="train")[0]["id"])
    lr = lambda: load_checkpoint(run)[1]["learner"]["opt_actor"]["param_groups"][0]["lr"]  # noqa: E731
    # the schedule runs to train.total_steps (400), not to the --max-steps pause (200)
    assert lr() == pytest.approx(3e-4 * lr_scale(200, 64, 400, 0.1)) and lr() > 0.5 * 3e-4
    dct("train", "--resume", run.id, "-q")
    run = find_run(runs_dir, run.id)
    assert run.info["env_steps"] == 400 and lr() == pytest.approx(0.1 * 3e-4)


def _leaves(d):
    for v in d.values():
        if isinstance(v, dict):
            yield from _leaves(v)
        else:
            yield v


@pytest.mark.slow
def test_sigint_leaves_readable_log_last_checkpoint_and_interrupted_status(tmp_path):
    runs_dir = tmp_path / "runs"
    env = {**os.environ, "DCT_RUNS_DIR": str(runs_dir)}
    cmd = [sys.executable, "-m", "dct.cli.main", "train", "recipes/quickstart.yaml", *TINY, "-q"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # it is really training: its registry entry counts env steps (a log header alone can precede minutes
    # of numba compilation on a cold cache, and a stop then leaves no step to read)
    stepping = lambda: any((row.get("env_steps") or 0) > 0 for row in list_runs(runs_dir)) if runs_dir.is_dir() else False  # noqa: E731
    wait_for(stepping, 600, "the training to take its first env steps", every_s=0.2)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    run = find_run(runs_dir, list_runs(runs_dir)[0]["id"])
    assert run.info["status"] == "interrupted"
    assert (run.dir / "log.mcap").is_file()
    log = read_run_logs(run.dir)
    assert log.complete and log.messages["/platoon/state"]
    step, _ = load_checkpoint(run)
    assert step == run.info["env_steps"] > 0
    with np.load(run.dir / "buffer.npz") as kept:  # the transitions, for the checkpoint the stop wrote
        assert int(kept["env_steps"]) == step and int(kept["size"]) == min(step, 200_000)
    assert f"dct train --resume {run.id}" in out
