"""Helpers shared by tests: recipes built in code, a constant-speed leader, the CLI in process, polling."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from dct.core.recipe import recipe_from_dict
from dct.data.leaders import LeaderProfile


def make_recipe(**sections):
    data = {"name": "t", "algo": {"name": "path-cacc"}}
    data.update(sections)
    return recipe_from_dict(data)


def constant_leader(speed_mps: float = 10.0, steps: int = 700, dt_s: float = 0.1) -> LeaderProfile:
    return LeaderProfile("const", np.full(steps, speed_mps), np.zeros(steps), dt_s)


def make_arrays(n_envs: int = 2, n_vehicles: int = 3, seed: int = 0, step: int = 0):
    """Random StepArrays of one vector-env step, with every null the writer must handle (leader
    fields, nothing held, no SINR on the diagonal)."""
    from dct.core.step_arrays import StepArrays

    rng = np.random.default_rng(seed)
    shape, links = (n_envs, n_vehicles), (n_envs, n_vehicles, n_vehicles)

    def follower_only(a: np.ndarray) -> np.ndarray:
        a[:, 0] = np.nan  # the leader has no predecessor
        return a

    delay_ms = rng.uniform(0, 300, links)
    delay_ms[rng.random(links) < 0.3] = np.nan  # nothing held from that sender
    sinr_db = rng.normal(10, 5, links)
    sinr_db[:, np.arange(n_vehicles), np.arange(n_vehicles)] = np.nan  # no link to itself
    return StepArrays(
        episode=np.full(n_envs, 3),
        step=np.full(n_envs, step),
        t_s=np.full(n_envs, step * 0.1),
        position_m=rng.uniform(0, 500, shape),
        speed_mps=rng.uniform(0, 30, shape),
        accel_mps2=rng.uniform(-3, 3, shape),
        command_mps2=rng.uniform(-3, 3, shape),
        gap_m=follower_only(rng.uniform(2, 40, shape)),
        spacing_error_m=follower_only(rng.normal(0, 2, shape)),
        speed_error_mps=follower_only(rng.normal(0, 1, shape)),
        reward=follower_only(-rng.random(shape)),
        collided=rng.random(n_envs) < 0.5,
        delay_ms=delay_ms,
        dropped=rng.random(links) < 0.2,
        adjacency=(rng.random(links) < 0.4).astype(np.int64),
        sinr_db=sinr_db,
    )


# --------------------------------------------------------------------------- the CLI in process (issue 12)
RUNNER = CliRunner()
CACC = "recipes/demo/path-cacc.yaml"
SMALL = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.seeds=[0, 1]", "--set", "leader.window_steps=100"]


def run_cli(*args, env: dict | None = None):
    """The CLI in process; asserts the promise of issue 12: exit 0 or 2, never an uncaught exception."""
    from dct.cli.main import app

    res = RUNNER.invoke(app, [str(a) for a in args], env=env)
    assert res.exit_code in (0, 2), (res.exit_code, res.output, res.exception)
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in res.output
    return res


def assert_one_red_line(res) -> str:
    """All a refused command printed is ONE line, `error: ...` on stderr (no traceback, no usage block)."""
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert res.stderr.strip() == lines[0].strip(), res.stderr
    return res.stderr


def accepted_or_one_red_line(*args, env: dict | None = None):
    """run_cli, and where the input is refused (exit 2) what it printed is one red line."""
    res = run_cli(*args, env=env)
    if res.exit_code == 2:
        assert_one_red_line(res)
    return res


def refused(*args, match: str, env: dict | None = None) -> str:
    """Exit 2 with ONE red line that contains `match` literally (no markup eaten)."""
    res = run_cli(*args, env=env)
    assert res.exit_code == 2, res.output
    stderr = assert_one_red_line(res)
    assert match in " ".join(stderr.split()), stderr
    return stderr


def registry_is_whole(runs_dir: Path) -> None:
    """Nothing half-written: no temp folders or files, every run folder has its three files."""
    from dct import registry

    if not runs_dir.is_dir():
        return
    for entry in runs_dir.iterdir():
        assert not entry.name.startswith(".tmp-"), entry
        if entry.is_dir():
            assert {"run.json", "recipe.yaml", "resolved.yaml"} <= {p.name for p in entry.iterdir()}, entry
            assert not [p for p in entry.iterdir() if p.name.endswith(".tmp")], entry
            assert registry.read_info(entry) is not None, entry


def copy_run(run_dir: Path, runs_dir: Path) -> Path:
    runs_dir.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copytree(run_dir, runs_dir / run_dir.name))


# --------------------------------------------------------------------------- polling
def wait_for(predicate, timeout_s: float, what: str, every_s: float = 0.05):
    """Poll `predicate` until it returns something truthy (returned) or fail after timeout_s naming `what`."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(every_s)


# --------------------------------------------------------------------------- learners
def collect(learner, env, obs, steps: int, *, warmup: bool = False):
    """Act (random_act when warmup, else exploring), step and store `steps` times.

    Returns the last observation and the commands taken, one (E, N-1) array a step."""
    commands = []
    for _ in range(steps):
        u, adjacency, extras = learner.random_act(obs) if warmup else learner.act(obs, True)
        res = env.step(u, adjacency)
        learner.store(extras, u, res.reward, res.final_obs, res.terminated)
        obs = res.obs
        commands.append(u)
    return obs, commands
