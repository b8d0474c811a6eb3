"""Two Ray "nodes" on this machine with separate filesystems: every cell runs on a worker node that cannot
see the driver's registry (a private tmpfs over it), its run comes home intact, and a node killed
mid-sweep has its cells retried on a second node until the sweep is complete."""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path

import pytest

from dct.core.recipe import recipe_from_dict
from dct.record.reader import read_run_logs
from dct.sweep import build_controller, create_sweep, run_sweep
from tests.helpers import wait_for
from tests.ray_nodes import WorkerNode, unshare_problem, wait_for_cpus

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("ray")]
REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "recipes" / "sweeps" / "tiny.yaml"


def _sweep_json(state) -> dict:
    try:
        return json.loads(state.path.read_text())
    except (OSError, ValueError):  # replaced while read: try again
        return {}


def _mid_sweep(state) -> bool:
    """One cell's run is home and another cell is running on the node."""
    cells = _sweep_json(state).get("cells", [])
    return any(c["status"] == "done" for c in cells) and any(c["status"] == "running" and c.get("node") for c in cells)


def _running_on(state, node: str) -> list[str]:
    return [c["key"] for c in _sweep_json(state).get("cells", []) if c["status"] == "running" and c.get("node") == node]


def _kill_mid_cell(state, node: WorkerNode) -> str:
    """Kill `node` while a cell on it is certainly unfinished; returns the node's id. A cell marked
    running may be reporting its end at that moment, so the node's task processes are frozen first
    (SIGSTOP; its raylet runs on, so the head does not declare it dead), the driver is given time to
    take in whatever was already sent, and the node is killed only if a cell is still running on it (a
    frozen cell cannot finish); otherwise the tasks are thawed and the next cell waited for."""
    for _ in range(10):
        wait_for(lambda: _mid_sweep(state), 240, "a cell home and another running on the node")
        first_node = next(c["node"] for c in _sweep_json(state)["cells"] if c.get("node"))
        node.signal(signal.SIGSTOP, workers_only=True)
        time.sleep(1.0)
        if _running_on(state, first_node):
            node.kill()
            return first_node
        node.signal(signal.SIGCONT, workers_only=True)
    raise AssertionError("every running cell finished before its node could be frozen, ten times")


def _local_metrics(state, key: str, folder: Path) -> dict:
    """metrics.json of the same cell evaluated here, in-process (the reference a shipped run must match)."""
    from dct.loops.evaluate import evaluate

    recipe = recipe_from_dict(state.recipes(key)[1])
    controller, parent = build_controller(recipe, str(folder), None)
    run = evaluate(recipe, folder, controller, parent=parent)
    return json.loads((run.dir / "metrics.json").read_text())


@pytest.fixture
def ray_head():
    problem = unshare_problem()
    if problem:
        pytest.skip(problem)
    import ray

    # a head that runs nothing (no CPUs): every cell must go to a worker node; failure detection in ~5 s
    # (1.5 s declared a live node dead on a loaded machine, and the sweep stalled without a node)
    ray.init(address="local", num_cpus=0, include_dashboard=False, log_to_driver=False,
             _system_config={"health_check_period_ms": 1000, "health_check_failure_threshold": 5})  # fmt: skip
    nodes: list[WorkerNode] = []
    try:
        yield ray, nodes
    finally:
        for node in nodes:
            if node.proc.poll() is None:
                node.kill()
        ray.shutdown()


def test_runs_come_home_and_a_lost_node_is_retried(ray_head, tmp_path):
    ray, nodes = ray_head
    runs, inputs = tmp_path / "runs", tmp_path / "inputs"
    runs.mkdir()
    inputs.mkdir()
    leader_csv = inputs / "my-leader.csv"  # a user's leader profile, only on the driver's disk
    leader_csv.write_bytes((REPO / "dct" / "data" / "ngsim" / "i80_0400_veh2139.csv").read_bytes())
    gcs = ray.get_runtime_context().gcs_address
    # 600-step episodes: a cell runs for a second or more, so "one home, another running" is a moment
    # the poll sees even when a loaded machine reports the tiny grid's cells all at once
    state = create_sweep(TINY, runs, [f"eval.profiles=[{leader_csv}]", "leader.window_steps=600"])
    hidden = [runs, inputs]
    nodes.append(WorkerNode(gcs, hidden, cpus=2))
    wait_for_cpus(ray, 2)

    result = {}
    driver = threading.Thread(target=lambda: result.update(state=run_sweep(state, runs, ray_address=gcs)))
    driver.start()
    first_node = _kill_mid_cell(state, nodes[0])  # a lost machine: its running cell never reports
    nodes.append(WorkerNode(gcs, hidden, cpus=2))
    driver.join(300)
    assert not driver.is_alive(), "the sweep did not finish after the second node joined"

    final = result["state"]
    assert final.data["status"] == "done" and final.data["storage"] == "ship"
    retried = [c for c in final.cells if c.get("attempts")]
    assert retried, "killing the node retried no cell"
    # an attempt lost before it reported its node (still starting) has none
    assert all(a["node"] in (first_node, None) and a["error"] for c in retried for a in c["attempts"])
    assert all(c["node"] != first_node for c in retried)  # their last attempt ran on the second node
    head = ray.get_runtime_context().get_node_id()[:6]
    assert all(c["node"] and not c["node"].endswith(head) for c in final.cells)
    assert not (final.dir / "incoming").exists()  # nothing left half-shipped

    local = tmp_path / "local"
    for cell in final.cells:
        run_dir = runs / cell["run"]
        info = json.loads((run_dir / "run.json").read_text())
        assert info["status"] == "done" and info["tags"]["cell"] == cell["key"]
        log = read_run_logs(run_dir)
        assert log.complete and log.messages, f"{cell['key']}: the shipped log is not whole"
        assert (run_dir / "recipe.yaml").read_text().count(str(leader_csv)) == 1  # the user's path, as given
        shipped = json.loads((run_dir / "metrics.json").read_text())
        assert shipped == _local_metrics(final, cell["key"], local), cell["key"]
