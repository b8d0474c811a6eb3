"""Issue 37, item 1: the cluster as README and docs/ray/cluster.yaml start it, with Ray 2.61's token
authentication: a token made by `ray get-auth-token --generate`, `ray start --head` (a subprocess, on
127.0.0.1) and a worker node `ray start --address` with RAY_AUTH_TOKEN_PATH naming it, a 2-cell sweep
whose runs come home, and a driver with a wrong token stopped by one line, exit 2, nothing written."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("ray")]
REPO = Path(__file__).resolve().parents[1]
RAY = Path(sys.executable).with_name("ray")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _node(args: list[str], env: dict) -> subprocess.Popen:
    """`ray start ... --block` in its own session: stopping it (by its process group, which this test
    started) stops that node's Ray processes, and no one else's (`ray stop` would stop every Ray here)."""
    return subprocess.Popen([str(RAY), "start", *args, "--block", "--disable-usage-stats"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip


def _stop(node: subprocess.Popen) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(node.pid, sig)
            node.wait(timeout=30)
            return
        except (ProcessLookupError, subprocess.TimeoutExpired):
            continue


def _wait_for_port(node: subprocess.Popen, port: int, timeout_s: float = 180) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert node.poll() is None, "`ray start --head` exited (see its log under the temp dir)"
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.5)
    raise AssertionError(f"the head did not listen on {port} within {timeout_s:g} s")


def _dct(args: list, env: dict, timeout_s: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dct", *map(str, args)], env=env, cwd=REPO, text=True,
                          capture_output=True, timeout=timeout_s)  # fmt: skip


def test_a_token_cluster_started_the_documented_way_runs_a_sweep_and_refuses_a_wrong_token(tmp_path) -> None:
    if not RAY.exists() or shutil.which("true") is None:
        pytest.skip("no `ray` command beside this Python")
    home = tmp_path / "home"
    home.mkdir()
    env = {**os.environ, "HOME": str(home), "PYTHONPATH": str(REPO), "RAY_AUTH_MODE": "token"}
    env.pop("RAY_AUTH_TOKEN", None)
    env.pop("RAY_ADDRESS", None)
    made = subprocess.run([str(RAY), "get-auth-token", "--generate"], env=env, capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    token = home / ".ray" / "auth_token"
    assert made.returncode == 0 and token.is_file(), made.stderr
    env["RAY_AUTH_TOKEN_PATH"] = str(token)
    port = _free_port()
    address = f"127.0.0.1:{port}"
    # Ray's sockets live under its temp dir, and a socket path has at most 107 bytes: pytest's are longer
    ray_tmp = tempfile.mkdtemp(prefix="dct-ray-", dir="/tmp")
    head = _node(["--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=0",
                  "--include-dashboard=false", f"--temp-dir={ray_tmp}"], env)  # fmt: skip
    worker = None
    try:
        _wait_for_port(head, port)
        worker = _node([f"--address={address}", "--node-ip-address=127.0.0.1", "--num-cpus=2"], env)
        runs_dir = tmp_path / "runs"
        spec = tmp_path / "two.yaml"
        spec.write_text((REPO / "recipes/sweeps/tiny.yaml").read_text()
                        .replace("algo: [path-cacc, dwoc]", "algo: [path-cacc]")
                        .replace("base: ../paper/dwoc.yaml", f"base: {REPO / 'recipes/paper/dwoc.yaml'}"))  # fmt: skip

        wrong = tmp_path / "wrong_token"
        wrong.write_text("0" * len(token.read_text().strip()))
        bad = _dct(["sweep", spec, "--ray", address, "--runs-dir", tmp_path / "bad-runs"],
                   {**env, "RAY_AUTH_TOKEN_PATH": str(wrong)}, 300)  # fmt: skip
        assert bad.returncode == 2, bad.stderr
        lines = [line for line in bad.stderr.splitlines() if line.strip()]
        assert lines[-1].startswith("error: --ray") and "token" in lines[-1], bad.stderr
        assert "Traceback" not in bad.stderr
        assert not (tmp_path / "bad-runs").exists() or not list((tmp_path / "bad-runs").rglob("run.json"))

        good = _dct(["sweep", spec, "--ray", address, "--ray-storage", "ship", "--runs-dir", runs_dir], env, 540)
        assert good.returncode == 0, good.stdout[-2000:] + good.stderr[-2000:]
        runs = [json.loads(p.read_text()) for p in runs_dir.glob("*/run.json")]
        assert len(runs) == 2 and all(r["status"] == "done" for r in runs), runs
        assert all((runs_dir / r["id"] / "metrics.json").is_file() for r in runs)
    finally:
        if worker is not None:
            _stop(worker)
        _stop(head)
        shutil.rmtree(ray_tmp, ignore_errors=True)
