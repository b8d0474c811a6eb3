"""The sweep's parent loop: dispatch ready jobs to a backend (at most `limit` at once), follow their
events, record every start and end in sweep.json (its only writer), and stop them on request."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from dct.registry import now_iso
from dct.sweep.jobs import pending_jobs
from dct.sweep.store import SweepState

STOP_GRACE_S = 60.0  # after a stop, how long running cells get to finish their logs and checkpoints


class Scheduler:
    """Runs the pending jobs of a sweep on a backend, at most `limit` at once, recording every end."""

    def __init__(self, state: SweepState, runs_dir: Path, backend, limit: int, display, threads: int):
        self.state, self.runs_dir, self.backend, self.limit = state, runs_dir, backend, limit
        self.display, self.threads = display, threads
        self.running: dict[str, tuple[Any, dict]] = {}
        self.ended: set[str] = set()
        self.stop = False
        self.pending = pending_jobs(state, runs_dir, threads, limit)

    # -- state changes (the only writer of sweep.json)
    def _cell(self, index: int) -> dict:
        return self.state.cells[index]

    def _mark_started(self, job: dict) -> None:
        if job["kind"] == "train":
            self.state.groups[job["group"]]["train_status"] = "running"
        else:
            self._cell(job["cell"]).update(status="running", started=now_iso(), error=None)
        self.state.save()

    def _mark_ended(self, job: dict, end: dict) -> None:
        self.ended.add(job["id"])
        if job["kind"] == "train":
            group = self.state.groups[job["group"]]
            group.update(train_status=end["status"], error=end.get("error"))
            if end.get("run"):
                group["train_run"] = end["run"]
        else:
            cell = self._cell(job["cell"])
            cell.update(status=end["status"], error=end.get("error"), ended=now_iso())
            if end.get("run"):
                cell["run"] = end["run"]
        self.state.save()
        self.display.job_finished(job["id"], end["status"])

    def _readiness(self, job: dict) -> str:
        """ready | wait | blocked: an eval of a learning cell waits for its group's training."""
        if job["kind"] == "train" or not self.state.groups[job["group"]]["learning"]:
            return "ready"
        status = self.state.groups[job["group"]]["train_status"]
        if status == "done":
            return "ready"
        return "wait" if status in ("pending", "running") else "blocked"

    def _dispatch(self) -> None:
        for job in list(self.pending):
            if len(self.running) >= self.limit or self.stop:
                return
            readiness = self._readiness(job)
            if readiness == "wait":
                continue
            self.pending.remove(job)
            if readiness == "blocked":
                group = self.state.groups[job["group"]]
                status = "failed" if group["train_status"] == "failed" else "interrupted"
                self._cell(job["cell"]).update(status=status, error=f"training {group['train_status']}")
                self.state.save()
                continue
            if job["kind"] == "eval" and self.state.groups[job["group"]]["learning"]:
                job["train_run"] = self.state.groups[job["group"]]["train_run"]
            self._mark_started(job)
            self.running[job["id"]] = (self.backend.submit(job), job)

    def _handle(self, event: tuple) -> None:
        kind, job_id = event[0], event[1]
        if job_id not in self.running:
            return
        job = self.running[job_id][1]
        if kind == "start":
            label = job["key"] if job["kind"] == "eval" else job["group"]
            self.display.job_started(job_id, f"{event[3]} {label}", int(event[2]))
        elif kind == "progress":
            self.display.job_advanced(job_id, int(event[2]), event[3])
        elif kind == "end" and job_id not in self.ended:
            self._mark_ended(job, event[2])

    def _reap(self) -> None:
        for job_id, (handle, job) in list(self.running.items()):
            done, why = self.backend.finished(handle)
            if not done:
                continue
            for event in self.backend.poll(0.2):  # its last events may still be in flight
                self._handle(event)
            if job_id not in self.ended:
                self._mark_ended(job, {"status": "interrupted" if self.stop else "failed", "error": why})
            del self.running[job_id]

    def loop(self) -> None:
        """Dispatch, collect events, reap finished jobs, until everything ran or `stop` is set."""
        while (self.pending or self.running) and not self.stop:
            self._dispatch()
            if not self.running:
                if self.pending and not self.stop:
                    # only evaluations waiting on trainings that will not come: nothing can run any more
                    for job in self.pending:
                        self._cell(job["cell"]).update(status="interrupted", error="its training did not finish")
                    self.pending = []
                    self.state.save()
                break
            for event in self.backend.poll(0.1):
                self._handle(event)
            self._reap()

    def shutdown(self) -> None:
        """Stop: ask every running job to finish (SIGTERM / Ray cancel), wait, then force."""
        self.stop = True
        for handle, _ in self.running.values():
            self.backend.cancel(handle)
        deadline = time.monotonic() + STOP_GRACE_S
        while self.running and time.monotonic() < deadline:
            for event in self.backend.poll(0.1):
                self._handle(event)
            self._reap()
        for job_id, (handle, job) in list(self.running.items()):
            self.backend.kill(handle)
            self._mark_ended(job, {"status": "interrupted", "error": "killed after the stop grace period"})
            del self.running[job_id]
