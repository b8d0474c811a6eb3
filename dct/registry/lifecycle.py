"""One run lifecycle: what a loop writing a run (train, evaluate) owes its run.json while it runs and when it ends.

    run = create_run(..., locked=True)            # or a claimed run, for a resume
    with run_lifecycle(run) as life:
        life.on_exit(recorder.close)              # cleanups, run last-registered first, whatever happens
        ...                                       # the loop: life.beat(env_steps=n) as it goes
        life.status = "done"

On leaving, the cleanups run, then run.json gets its closing fields and the status: what the body set,
"interrupted" on Ctrl-C (when the loop does not catch signals itself), "failed" on any other exception,
whose message becomes run.json's `error`. finish() releases the writer lock.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager

from dct.registry.clock import now_iso
from dct.registry.runs import HEARTBEAT_S, Run


class RunLife:
    """A run while its loop writes it: the status it will finish with, the error, the heartbeat."""

    def __init__(self, run: Run):
        self.run = run
        self.status = "failed"  # until the body says how it ended
        self.error: str | None = None
        # the closing fields (a function: read when the run ends), written with `error` in one update
        self.end_fields: Callable[[], dict] | None = None
        self._cleanups = ExitStack()
        self._last_beat = time.monotonic()

    def on_exit(self, cleanup: Callable[[], object]) -> None:
        """Run `cleanup` when the lifecycle ends, before run.json's closing write (last registered first)."""
        self._cleanups.callback(cleanup)

    def restart_beat(self) -> None:
        """The next heartbeat is due HEARTBEAT_S from now (a loop's setup is not progress)."""
        self._last_beat = time.monotonic()

    def beat(self, **fields) -> None:
        """Refresh run.json's heartbeat (with `fields`, e.g. the progress) at most every HEARTBEAT_S."""
        if time.monotonic() - self._last_beat > HEARTBEAT_S:
            self.run.update(**fields, heartbeat=now_iso())
            self._last_beat = time.monotonic()

    def beating(self, progress: Callable[[int], None] | None) -> Callable[[int], None]:
        """A progress callback that also beats (the first beat due HEARTBEAT_S from now)."""
        self.restart_beat()

        def step(n: int) -> None:
            self.beat()
            if progress:
                progress(n)

        return step


@contextmanager
def run_lifecycle(
    run: Run, *, interrupt: bool = True, finish_done: bool = True, record_error: bool = True
) -> Iterator[RunLife]:
    """The run's lifetime around a loop (see the module docstring). interrupt=False: a KeyboardInterrupt
    leaves the status as the body set it (a loop that turns signals into a stop flag reports its own
    "interrupted"). finish_done=False: a "done" run is left running, for the caller to finish once its
    outputs exist (an eval run is done when metrics.json is written); every other status is finished here.
    record_error=False: an exception fails the run without an `error` in run.json (a study keeps its
    trials' errors in its own files)."""
    life = RunLife(run)
    try:
        yield life
    except KeyboardInterrupt:
        if interrupt:
            life.status = "interrupted"
        raise
    except Exception as exc:
        if record_error:
            life.error = str(exc)
        raise
    finally:
        try:
            life._cleanups.close()
        finally:
            if life.end_fields is not None:
                run.update(**life.end_fields(), error=life.error)
            elif life.error:
                run.update(error=life.error)
            if life.status != "done" or finish_done:
                run.finish(life.status)


@contextmanager
def stop_on_signals() -> Iterator[dict]:
    """SIGINT / SIGTERM set flag["stop"] instead of killing the loop, so the log and checkpoint get finished."""
    flag = {"stop": False}

    def handler(signum, frame):
        flag["stop"] = True

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
