"""The tiny sweep (recipes/sweeps/tiny.yaml) on 1 and on 2 Ray worker "nodes" of 1 CPU each, each in its
own mount namespace (runs shipped home), alternated 1 2 1 2 ... after one untimed warm-up sweep;
prints the wall times and the speed-up (median over the rounds).
Both nodes share this machine's cores. Needs root (unshare -m) and Ray."""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from dct.sweep import create_sweep, run_sweep  # noqa: E402
from tests.ray_nodes import WorkerNode, unshare_problem, wait_for_cpus  # noqa: E402

TINY = REPO / "recipes" / "sweeps" / "tiny.yaml"
ROUNDS = 3


def _sweep_wall_s(runs: Path, gcs: str) -> float:
    state = create_sweep(TINY, runs)
    t0 = time.perf_counter()
    state = run_sweep(state, runs, ray_address=gcs, storage="ship")
    wall_s = time.perf_counter() - t0
    if state.data["status"] != "done":
        raise SystemExit(f"sweep {state.id} ended {state.data['status']}")
    return wall_s


def main() -> int:
    problem = unshare_problem()
    if problem:
        print(f"skipped: {problem}")
        return 0
    import ray

    ray.init(address="local", num_cpus=0, include_dashboard=False, log_to_driver=False)
    gcs = ray.get_runtime_context().gcs_address
    nodes: list[WorkerNode] = []
    times: dict[int, list[float]] = {1: [], 2: []}
    try:
        with tempfile.TemporaryDirectory() as folder:
            runs = Path(folder) / "runs"
            runs.mkdir()
            nodes.append(WorkerNode(gcs, [runs], cpus=1))
            wait_for_cpus(ray, 1)
            _sweep_wall_s(runs, gcs)  # untimed: the first cells also warm the file cache for the imports
            for _ in range(ROUNDS):
                for n in (1, 2):
                    while len(nodes) < n:
                        nodes.append(WorkerNode(gcs, [runs], cpus=1))
                    while len(nodes) > n:
                        nodes.pop().kill()
                    wait_for_cpus(ray, n)
                    time.sleep(2.0)  # let the node's idle workers settle before timing
                    times[n].append(_sweep_wall_s(runs, gcs))
                    print(f"{n} node(s): {times[n][-1]:.1f} s", flush=True)
    finally:
        for node in nodes:
            node.kill()
        ray.shutdown()
    one, two = statistics.median(times[1]), statistics.median(times[2])
    print(f"tiny sweep (4 cells), median of {ROUNDS}: 1 node {one:.1f} s, 2 nodes {two:.1f} s, "
          f"speed-up {one / two:.2f}x (both nodes share this machine's cores)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
