"""The worker side of a sweep: one job (a training run, or one cell's evaluation) in a child process or
Ray task, reporting start, progress and end through an event queue."""

from __future__ import annotations

import os
import signal
import threading
import time
import traceback

from dct.core.errors import DctError
from dct.core.recipe import Recipe, recipe_from_dict

PROGRESS_EVERY_S = 0.25  # children batch progress events so the queue carries a few per second


class _Reporter:
    """The progress callback handed to train/evaluate in a child: batches advances into queue events.
    `on_checkpoint` runs each time the step count passes a checkpoint (train attaches one just before
    it reports those steps): how a remote cell ships its checkpoints home as they are written."""

    def __init__(self, events, job_id: str, start: int = 0, checkpoint_every: int = 0, on_checkpoint=None):
        self.events, self.job_id = events, job_id
        self.pending, self.info, self.last = 0, None, 0.0
        self.steps, self.every, self.on_checkpoint = start, checkpoint_every, on_checkpoint

    def __call__(self, n: int = 1, **fields) -> None:
        self.pending += int(n)
        before, self.steps = self.steps, self.steps + int(n)
        if fields.get("info") is not None:
            self.info = fields["info"]
        if time.monotonic() - self.last >= PROGRESS_EVERY_S:
            self.flush()
        if self.on_checkpoint and self.every and self.steps // self.every > before // self.every:
            self.on_checkpoint()

    def flush(self) -> None:
        if self.pending or self.info is not None:
            self.events.put(("progress", self.job_id, self.pending, self.info))
        self.pending, self.info, self.last = 0, None, time.monotonic()


def _limit_threads(threads: int) -> None:
    # several cells share the machine: one BLAS/torch pool per cell sized to its share of the cores
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)


def _torch_threads(threads: int | None, jobs: int = 1) -> None:
    """The cell's torch threads; None: from the free cores, shared by `jobs` cells (dct.agents.threads)."""
    from dct.agents.threads import set_torch_threads

    set_torch_threads(threads, jobs)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _watch_parent(parent_pid: int) -> None:
    """Stop this cell (SIGTERM to itself) when the sweep process that started it dies, even by SIGKILL:
    the cell then finishes its log as interrupted instead of running on unrecorded."""
    while True:
        time.sleep(0.25)
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGTERM)
            return


def error_text(exc: BaseException) -> str:
    """The first line of an error, at most 500 characters: what sweep.json records of a failed job."""
    return f"{type(exc).__name__}: {exc}".splitlines()[0][:500]


def _token(job: dict) -> str:
    """The id this attempt's events carry: the scheduler ignores events of an attempt it gave up on."""
    return job.get("token") or job["id"]


def run_job(job: dict, events) -> str:
    """Run one job (a training run or one cell's evaluation) and report through `events` (anything
    with put()). Returns the job's final status. Runs in a child process or a Ray task; with
    job["storage"] == "ship" it runs in a scratch registry on its node and ships its run home."""
    from dct.sweep.node import NodeHome

    _limit_threads(job.get("threads", 1))
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise_interrupt)
    if job.get("parent_pid"):
        threading.Thread(target=_watch_parent, args=(job["parent_pid"],), daemon=True).start()
    end = {"status": "failed", "run": None, "error": None}
    home = None
    try:
        home = NodeHome(job, events, _token(job))
        events.put(("placed", _token(job), home.node))
        if job["kind"] == "train":
            end.update(_train_job(home.job, events, home.sync))
        else:
            end.update(_eval_job(home.job, events))
    except KeyboardInterrupt:
        end.update(status="interrupted", error="interrupted")
    except Exception as exc:  # a failed cell must not take the sweep down: it is recorded and reported
        end.update(status="failed", error=error_text(exc), traceback=traceback.format_exc())
    if home is not None:
        try:
            home.finish()
        except Exception as exc:  # the run could not be shipped: the driver must not count it
            end.update(status="failed", run=None, error=f"shipping the run home: {error_text(exc)}",
                       traceback=traceback.format_exc())  # fmt: skip
    if job.get("parent_pid") and os.getppid() != job["parent_pid"] and hasattr(events, "cancel_join_thread"):
        events.cancel_join_thread()  # nobody reads the queue any more: do not wait on it at exit
    events.put(("end", _token(job), end))
    return end["status"]


def _train_job(job: dict, events, on_checkpoint=None) -> dict:
    import inspect

    from dct.loops.train import train
    from dct.record.checkpoint import load_checkpoint
    from dct.registry import find_run

    _torch_threads(job.get("threads", 1), job.get("parallel_jobs", 1))
    recipe = recipe_from_dict(job["recipe"], source=f"group {job['group']}")
    resume, start = None, 0
    if job.get("resume_run"):
        try:
            candidate = find_run(job["runs_dir"], job["resume_run"])
            start, _ = load_checkpoint(candidate)
            resume = candidate
        except DctError:
            resume, start = None, 0  # nothing usable to resume from: train afresh
    point = None
    if resume is None and job.get("start_from"):  # a shipped training state (--trained-from policies)
        point = start_point(job["start_from"])
        start = point.env_steps
    reporter = _Reporter(events, _token(job), start, recipe.record.checkpoint_every_steps, on_checkpoint)
    tags = job["tags"]
    kwargs = {"tags": tags} if "tags" in inspect.signature(train).parameters else {}
    if point is not None:
        kwargs["start_from"] = point
    if job.get("buffer_on_stop") is False:
        kwargs["buffer_on_stop"] = False
    events.put(("start", _token(job), recipe.train.total_steps, "train"))
    if start:
        reporter.pending += start
    run = train(recipe, job["runs_dir"], recipe_text=job["recipe_text"], resume=resume, progress=reporter, **kwargs)
    reporter.flush()
    if run.info.get("tags") != tags:
        run.update(tags=tags)
    return {"status": "done" if run.status == "done" else "interrupted", "run": run.id}


def start_point(origin: dict):
    """The StartPoint of a shipped policy's training state ({"name", "folder"} as a sweep group holds it)."""
    from dct.loops.train import StartPoint
    from dct.policies.bundle import load_state
    from dct.policies.catalog import locate_policy

    policy = locate_policy(origin["name"], origin.get("folder"), origin.get("sha256"))
    steps, ckpt = load_state(policy)
    recorded = {k: v for k, v in origin.items() if k != "driver_folder"}  # the run names the driver's folder
    recorded["folder"] = origin.get("driver_folder", origin.get("folder"))
    return StartPoint(steps, ckpt, {**recorded, "source_run": policy.meta.get("source_run")})


def build_controller(recipe: Recipe, runs_dir: str, train_run: str | None, policy: dict | None = None):
    """(controller, parent run id or None) for a cell's evaluation: the policy of the group's training
    run, or the shipped policy that stands in for it, for a learning method; else the classical
    controller of the recipe."""
    from dct.controllers.factory import build_controller as build
    from dct.policies.catalog import locate_policy
    from dct.policies.load import load_shipped_controller
    from dct.registry import find_run

    if recipe.is_learning and policy is not None:
        return load_shipped_controller(locate_policy(policy["name"], policy.get("folder"), policy.get("sha256")), recipe), None
    source = find_run(runs_dir, train_run) if recipe.is_learning else None
    return build(recipe, source), (source.id if source is not None else None)


def _eval_job(job: dict, events) -> dict:
    from dct.loops.evaluate import evaluate, total_eval_steps

    recipe = recipe_from_dict(job["recipe"], source=f"cell {job['key']}")
    if recipe.is_learning:
        _torch_threads(job.get("threads", 1), job.get("parallel_jobs", 1))
    controller, parent = build_controller(recipe, job["runs_dir"], job.get("train_run"), job.get("policy"))
    tags = {**job["tags"], "policy": job["policy"]["name"]} if job.get("policy") else job["tags"]
    reporter = _Reporter(events, _token(job))
    total = total_eval_steps(recipe)
    events.put(("start", _token(job), total, "eval"))
    run = evaluate(
        recipe, job["runs_dir"], controller, recipe_text=job["recipe_text"], parent=parent, progress=reporter,
        tags=tags, parallel_jobs=job.get("parallel_jobs", 1),
    )
    reporter.flush()
    if getattr(controller, "solutions", None):
        from dct.loops.oracle import record_preview

        record_preview(run, controller)  # the preview bound's QP objectives, and the check its log follows them
    return {"status": "done", "run": run.id}


def process_main(job: dict, events) -> None:
    """Entry point of a spawned cell process."""
    run_job(job, events)
