"""The sweep's parent loop: dispatch ready jobs to a backend (at most `limit` at once), follow their
events, record every start and end in sweep.json (its only writer), and stop them on request."""

from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Any

from dct.core.errors import DctError
from dct.registry import list_runs, now_iso
from dct.sweep.jobs import pending_jobs
from dct.sweep.store import SweepState

STOP_GRACE_S = 60.0  # after a stop, how long running cells get to finish their logs and checkpoints


class Scheduler:
    """Runs the pending jobs of a sweep on a backend, at most `limit` at once, recording every end."""

    def __init__(self, state: SweepState, runs_dir: Path, backend, limit: int, display, threads: int,
                 *, storage: str = "local", home=None, retries: int = 0, parallel: int | None = None,
                 train: bool = True):  # fmt: skip
        self.state, self.runs_dir, self.backend, self.limit = state, runs_dir, backend, limit
        self.display, self.threads = display, threads
        self.home, self.retries = home, retries
        self.running: dict[str, tuple[Any, dict]] = {}
        self.ended: set[str] = set()
        self.stop = False
        # `parallel`: how many cells will really run at once (Ray may be handed more than it runs)
        self.pending = pending_jobs(state, runs_dir, threads, parallel or limit, train)
        for job in self.pending:
            job.update(storage=storage, attempt=1, token=f"{job['id']}#1")

    def _target(self, job: dict) -> dict:
        """The sweep.json record a job reports into: its group (training) or its cell (evaluation)."""
        return self.state.groups[job["group"]] if job["kind"] == "train" else self._cell(job["cell"])

    def _by_token(self, token: str) -> dict | None:
        """The running job an event belongs to; None for an attempt that was given up (a lost node's)."""
        for _, job in self.running.values():
            if job["token"] == token:
                return job
        return None

    # -- state changes (the only writer of sweep.json)
    def _cell(self, index: int) -> dict:
        return self.state.cells[index]

    def _mark_started(self, job: dict) -> None:
        if job["kind"] == "train":
            self.state.groups[job["group"]]["train_status"] = "running"
        else:
            self._cell(job["cell"]).update(status="running", started=now_iso(), error=None)
        self.state.save()

    def _save_traceback(self, job: dict, text: str) -> None:
        log_dir = self.state.dir / "errors"
        log_dir.mkdir(parents=True, exist_ok=True)
        name = re.sub(r"[^A-Za-z0-9._=,-]", "_", job["id"])[:150]
        (log_dir / f"{name}.txt").write_text(text)

    def _mark_ended(self, job: dict, end: dict) -> None:
        self.ended.add(job["id"])
        if end.get("traceback"):
            self._save_traceback(job, end["traceback"])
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

    def _priority(self, job: dict) -> int:
        """0: a learner's evaluation whose training is done; 1: trainings (and the evaluations that wait
        on them, after them, so a training to resume starts before its cells are judged); 2: classical."""
        group = self.state.groups[job["group"]]
        if job["kind"] == "train" or not group["learning"]:
            return 1 if job["kind"] == "train" else 2
        return 0 if group["train_status"] == "done" else 1

    def _dispatch(self) -> None:
        # a finished training's evaluations go before the trainings still to start: its cells are results
        # at once, not after every other training of the sweep (hours, on a 1M-step sweep); trainings
        # still start before classical cells, the long poles first
        for job in sorted(self.pending, key=self._priority):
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
            if job["kind"] == "eval" and (group := self.state.groups[job["group"]])["learning"]:
                job["train_run"] = group["train_run"]
                job["policy"] = group.get("policy")
            self._mark_started(job)
            try:
                payload = self.home.payload(job) if self.home is not None else job
            except (OSError, DctError) as exc:
                self._mark_ended(job, {"status": "failed", "error": f"packing its inputs: {exc}"})
                continue
            self.running[job["id"]] = (self.backend.submit(payload), job)

    def _receive(self, job: dict, run_id: str, ops: list, final: bool) -> None:
        """A shipped piece of the job's run; a training run is remembered at once, so that a lost node
        or a lost driver resumes it from its last shipped checkpoint."""
        if job["kind"] == "train" and self.state.groups[job["group"]].get("train_run") != run_id:
            self.state.groups[job["group"]]["train_run"] = run_id
            job["resume_run"] = run_id
            self.state.save()
        self.home.receive(run_id, ops, final)

    def _handle(self, event: tuple) -> None:
        kind, job = event[0], self._by_token(event[1])
        if job is None:
            return
        job_id = job["id"]
        if kind == "placed":
            self._target(job)["node"] = event[2]
            self.state.save()
            self.display.job_placed(job_id, event[2])
        elif kind == "ship":
            try:
                self._receive(job, event[2], event[3], event[4])
            except (OSError, DctError) as exc:
                self.backend.kill(self.running[job_id][0])
                self._mark_ended(job, {"status": "failed", "error": f"receiving its run: {exc}"})
        elif kind == "start":
            label = job["key"] if job["kind"] == "eval" else job["group"]
            self.display.job_started(job_id, f"{event[3]} {label}", int(event[2]))
        elif kind == "progress":
            self.display.job_advanced(job_id, int(event[2]), event[3])
        elif kind == "end" and job_id not in self.ended:
            self._mark_ended(job, event[2])

    def _retry(self, job: dict, why: str | None) -> None:
        """Its node was lost: record the attempt and queue the job again (a training resumes from the
        checkpoint it last shipped, an evaluation starts afresh). The lost attempt's late events, if
        any, carry its old token and are ignored: one job never has two attempts the driver listens to."""
        target = self._target(job)
        target.setdefault("attempts", []).append(  # node None: lost before it reported where it ran
            {"attempt": job["attempt"], "node": target.pop("node", None), "error": why, "ended": now_iso()}
        )
        if job["kind"] == "train":
            target["train_status"] = "pending"
            job["resume_run"] = target.get("train_run") or job.get("resume_run") or self._written_run(job)
        else:
            target.update(status="pending", error=f"retrying: {why}")
        job["attempt"] += 1
        job["token"] = f"{job['id']}#{job['attempt']}"
        self.state.save()
        self.display.job_finished(job["id"], "retrying")
        self.pending.insert(0, job)

    def _written_run(self, job: dict) -> str | None:
        """The run a lost training wrote straight into the registry (shared storage: nothing was
        shipped, so sweep.json does not know its id yet)."""
        for row in list_runs(self.runs_dir, kind="train"):  # newest first
            tags = row.get("tags") or {}
            if (tags.get("sweep"), tags.get("group"), tags.get("role")) == (self.state.id, job["group"], "train"):
                return row["id"]
        return None

    def _reap(self) -> None:
        for job_id, (handle, job) in list(self.running.items()):
            done, why, lost = self.backend.finished(handle)
            if not done:
                continue
            for event in self.backend.poll(0.2):  # its last events may still be in flight
                self._handle(event)
            del self.running[job_id]
            if job_id in self.ended:
                continue
            if lost and not self.stop and job["attempt"] <= self.retries:
                self._retry(job, why)
            else:
                self._mark_ended(job, {"status": "interrupted" if self.stop else "failed", "error": why})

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
            del self.running[job_id]
            self._mark_ended(job, {"status": "interrupted", "error": "killed after the stop grace period"})
