"""run_sweep: one call runs (or resumes) a sweep to its end or to a stop signal."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path

from dct.core.errors import DctError
from dct.registry import list_runs, pid_alive, this_process
from dct.sweep.backends import LocalBackend, RayBackend
from dct.sweep.display import NullDisplay, SweepDisplay
from dct.sweep.home import RunsHome, storage_mode
from dct.sweep.jobs import needs_training
from dct.sweep.reconcile import reconcile
from dct.sweep.scheduler import Scheduler
from dct.sweep.store import SweepState


def _alive_elsewhere(record: dict) -> bool:
    # this very process is not "another" runner: a sweep it ran before in-process has ended
    return record.get("pid") != os.getpid() and pid_alive(record.get("pid"), record.get("host"))


def _check_not_running(state: SweepState, runs_dir: Path) -> None:
    """Refuse to run a sweep whose previous process, or one of its cells, is still alive."""
    if state.data.get("status") == "running" and _alive_elsewhere(state.data):
        raise DctError(f"sweep {state.id} is still running (pid {state.data['pid']})")
    for row in list_runs(runs_dir, status="running"):
        if (row.get("tags") or {}).get("sweep") == state.id and _alive_elsewhere(row):
            raise DctError(f"run {row['id']} of sweep {state.id} is still running (pid {row['pid']}); "
                           "wait for it to stop")


TRAINING_PENDING = "training-pending"  # a --no-train run ended with every cell it could run done


def _final_status(state: SweepState, stopped: bool, train: bool = True) -> str:
    counts = state.counts()
    if stopped:
        return "interrupted"
    if counts.get("done", 0) == len(state.cells):
        return "done"
    if counts.get("failed"):
        return "failed"
    if not train and all(c["status"] == "done" or needs_training(state, c) for c in state.cells):
        return TRAINING_PENDING
    return "interrupted"


def _run_until_done_or_stopped(scheduler: Scheduler) -> None:
    """The scheduler's loop with SIGINT/SIGTERM turned into a stop (its running cells finish)."""

    def on_signal(signum, frame):
        scheduler.stop = True  # the loop notices within one poll and stops the running cells

    in_main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
    try:
        try:
            scheduler.loop()
        except KeyboardInterrupt:
            scheduler.stop = True
        if scheduler.stop:
            scheduler.shutdown()
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


DEFAULT_RETRIES = 2  # how often a cell whose node was lost is run again before it counts as failed


def run_sweep(
    state: SweepState, runs_dir: str | Path, *, jobs: int | None = None, ray_address: str | None = None,
    display: SweepDisplay | None = None, command: str | None = None, threads: int = 1,
    storage: str = "auto", retries: int = DEFAULT_RETRIES, train: bool = True,
) -> SweepState:
    """Run every cell of the sweep that is not done yet (a fresh sweep, or a resumed one).

    Locally (ray_address None): at most `jobs` (default: cores) spawned processes at once. With
    ray_address ("auto", an address, or "local" to start a Ray instance here with `jobs` CPUs): one Ray
    task per job asking for `threads` CPUs, at most `jobs` at once (default: every ready job is handed
    to Ray, which runs cluster CPUs / threads of them at once and lets an autoscaler see the rest).
    `storage` (see home.storage_mode): "shared" cells write into runs_dir directly (a path every node
    mounts; the default for "local"), "ship" cells write on their node and ship each run home into
    runs_dir (the default for a cluster). A cell whose node is lost runs again up to `retries` times
    (training from its last shipped checkpoint), each attempt recorded in sweep.json. SIGINT/SIGTERM
    stop the sweep: running cells finish as interrupted and the sweep's status says so; `run_sweep`
    again (dct sweep --resume) runs what is left. `threads`: torch and BLAS threads per cell; the nets
    are small, and a cell with more threads than it has free cores stalls in spin-waits (a DCT-MARL
    cell next to a busy core: 43 env steps/s at 2 threads, ~380 at 1). train=False runs only the cells
    that need no training (jobs.pending_jobs); the sweep then ends `training-pending` when those are done,
    and a later run with train=True (dct sweep --resume) runs the trainings and their evaluations.
    """
    runs_dir = Path(runs_dir)
    _check_not_running(state, runs_dir)
    reconcile(state, runs_dir)
    if command:
        state.data["commands"].append(command)
    mode = storage_mode(ray_address, storage)
    backend = LocalBackend() if ray_address is None else RayBackend(ray_address, jobs)
    scheduler = None
    try:
        if ray_address is None:
            limit = parallel = max(1, int(jobs or os.cpu_count() or 1))
        else:
            limit = max(1, int(jobs or len(state.cells) + len(state.groups)))
            parallel = min(limit, max(1, backend.cpus() // max(1, threads)))
        home = RunsHome(state.dir, runs_dir, ship=mode == "ship") if mode != "local" else None
        scheduler = Scheduler(state, runs_dir, backend, limit, display or NullDisplay(), threads,
                              storage=mode, home=home, retries=retries, parallel=parallel, train=train)  # fmt: skip
        state.data.update(status="running", **this_process(),
                          backend="local" if ray_address is None else f"ray:{ray_address}", jobs=parallel,
                          storage=mode, retries=retries)  # fmt: skip
        state.save()
        _run_until_done_or_stopped(scheduler)
    finally:
        backend.close()
    state.data["status"] = _final_status(state, scheduler is not None and scheduler.stop, train)
    if state.data["status"] == "done" and mode == "ship":
        RunsHome(state.dir, runs_dir).clear()
    state.save()
    return state
