"""Ray worker "nodes" on this machine with their own filesystems (a private mount namespace each, made
by `unshare -m`, with tmpfs over the paths they must not see), for tests/test_ray_cluster.py and
benchmarks/bench_ray_nodes.py."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from dct.sweep.node import SCRATCH_ENV
from tests.helpers import wait_for

RAY = Path(sys.executable).with_name("ray")


def unshare_problem() -> str | None:
    """Why a private mount namespace cannot be made here (None: it can), found by trying."""
    with tempfile.TemporaryDirectory() as folder:
        try:
            done = subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs tmpfs {folder}"],
                                  capture_output=True, text=True, timeout=20)  # fmt: skip
        except (OSError, subprocess.SubprocessError) as exc:
            return f"unshare is unavailable: {exc}"
    return None if done.returncode == 0 else f"unshare -m is not permitted: {done.stderr.strip()}"


class WorkerNode:
    """`ray start` joined to the head, inside its own mount namespace with a private tmpfs over each of
    `hidden` (the registry, the user's input files: it sees none of the driver's), killable as a whole
    like a lost machine."""

    def __init__(self, gcs: str, hidden: list[Path], cpus: int):
        scratch = hidden[0] / ".node-scratch"  # inside the private tmpfs: the node's own disk
        mounts = " && ".join(f"mount -t tmpfs tmpfs {p}" for p in hidden)
        script = (f"{mounts} && mkdir -p {scratch} && exec {RAY} start "
                  f"--address={gcs} --num-cpus={cpus} --block --disable-usage-stats")  # fmt: skip
        env = {**os.environ, SCRATCH_ENV: str(scratch)}
        self.proc = subprocess.Popen(["unshare", "-m", "sh", "-c", script], env=env, start_new_session=True,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip

    def _namespace(self) -> str | None:
        try:
            return os.readlink(f"/proc/{self.proc.pid}/ns/mnt")
        except OSError:
            return None

    def signal(self, sig: int, workers_only: bool = False) -> None:
        """Send `sig` to every process in the node's mount namespace (raylet, workers, the cell), or only to
        its Ray worker processes (those running tasks: their title starts with "ray::"), so that the
        raylet keeps answering the head's health checks."""
        ns = self._namespace()
        for pid in (int(p) for p in os.listdir("/proc") if p.isdigit()):
            try:
                if not ns or pid == os.getpid() or os.readlink(f"/proc/{pid}/ns/mnt") != ns:
                    continue
                if workers_only and not Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::"):
                    continue
                os.kill(pid, sig)
            except OSError:
                continue

    def kill(self) -> None:
        """SIGKILL the whole node, like a lost machine."""
        self.signal(signal.SIGKILL)
        self.proc.wait(10)


def wait_for_cpus(ray, n: int, timeout_s: float = 60) -> None:
    """Until the cluster has exactly n CPUs, all free (nodes joined, a killed one gone)."""
    free = lambda: ray.cluster_resources().get("CPU", 0) == ray.available_resources().get("CPU", 0) == n  # noqa: E731
    wait_for(free, timeout_s, f"the cluster to come to {n} free CPUs", every_s=0.2)
