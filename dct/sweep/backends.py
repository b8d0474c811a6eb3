"""Where a sweep's jobs run: spawned local processes, or Ray tasks. Both give the scheduler the same
face: submit, poll events, finished? (and was its machine lost?), cancel, kill, close."""

from __future__ import annotations

import importlib.util
import os
import queue as queue_mod
import signal

from dct.core.errors import DctError, RayAuthError
from dct.sweep.worker import error_text, process_main, run_job

RAY_MISSING = "--ray needs Ray, which a plain install leaves out: pip install 'dct[ray]'"


def require_ray() -> None:
    """DctError naming the ray extra when Ray is not installed (looked up, not imported: seconds saved)."""
    if importlib.util.find_spec("ray") is None:
        raise DctError(RAY_MISSING)


class LocalBackend:
    """One spawned process per job (libsumo runs one simulation per process); events via an mp queue."""

    def __init__(self):
        import multiprocessing as mp

        self.ctx = mp.get_context("spawn")
        self.events = self.ctx.Queue()

    def cpus(self) -> int:
        return os.cpu_count() or 1

    def submit(self, job: dict):
        job = {**job, "parent_pid": os.getpid()}
        proc = self.ctx.Process(target=process_main, args=(job, self.events), name=f"dct-{job['id']}"[:60])
        proc.start()
        return proc

    def poll(self, timeout_s: float) -> list:
        out = []
        try:
            out.append(self.events.get(timeout=timeout_s))
            while True:
                out.append(self.events.get_nowait())
        except queue_mod.Empty:
            pass
        return out

    def finished(self, proc) -> tuple[bool, str | None, bool]:
        """(ended?, why it ended without reporting, lost?): a local process is never "lost" (there is
        no other machine to retry it on)."""
        if proc.is_alive():
            return False, None, False
        proc.join()
        return True, f"worker process exited with code {proc.exitcode}", False

    def cancel(self, proc) -> None:
        if proc.is_alive():
            os.kill(proc.pid, signal.SIGTERM)

    def kill(self, proc) -> None:
        if proc.is_alive():
            proc.kill()
            proc.join(5)

    def close(self) -> None:
        self.events.close()


def _lost_errors(ray) -> tuple[type, ...]:
    """Ray's errors for a task whose worker or node went away (retry it), as opposed to its own failure."""
    ex = ray.exceptions
    return (ex.WorkerCrashedError, ex.NodeDiedError, ex.LocalRayletDiedError, ex.ObjectLostError,
            ex.OwnerDiedError, ex.RaySystemError)  # fmt: skip


_TOKEN_HOWTO = ("copy the cluster's token (`ray get-auth-token` on its head) to ~/.ray/auth_token here, or point "
                "RAY_AUTH_TOKEN_PATH at it; a new cluster's token comes from `ray get-auth-token --generate` "
                "(docs/ray/cluster.yaml)")


def token_source() -> str:
    """Where Ray reads this machine's token from, first match wins: $RAY_AUTH_TOKEN, the file
    $RAY_AUTH_TOKEN_PATH names, else ~/.ray/auth_token."""
    if os.environ.get("RAY_AUTH_TOKEN"):
        return "$RAY_AUTH_TOKEN"
    if os.environ.get("RAY_AUTH_TOKEN_PATH"):
        return f"$RAY_AUTH_TOKEN_PATH ({os.environ['RAY_AUTH_TOKEN_PATH']})"
    return "~/.ray/auth_token"


def check_ray_token(address: str) -> None:
    """RayAuthError, before anything is dispatched, when `address` is a cluster (not "local", which
    makes its own token), Ray's token authentication is on and Ray's own loader finds no token here."""
    if address == "local":
        return
    try:
        from ray._raylet import AuthenticationMode, AuthenticationTokenLoader, get_authentication_mode
    except ImportError:  # a Ray without token authentication (or none: RayBackend says so)
        return
    if get_authentication_mode() != AuthenticationMode.TOKEN:
        return
    loader = AuthenticationTokenLoader.instance()
    loader.reset_cache()
    try:
        found = loader.has_token(ignore_auth_mode=True)
    except Exception:  # noqa: BLE001 - an unreadable RAY_AUTH_TOKEN_PATH file: no token either
        found = False
    if not found:
        raise RayAuthError(f"--ray {address}: Ray's token authentication is on and no token was found "
                           f"(looked in {token_source()}); {_TOKEN_HOWTO}")


class RayBackend:
    """One Ray task per job, asking for as many CPUs as its torch threads (a fresh worker process each:
    max_calls=1; Ray's own retries off, the scheduler retries lost cells itself). Events travel through
    a Ray queue pinned to the driver's node, so it survives any worker node."""

    def __init__(self, address: str, n_cpus: int | None):
        try:
            import ray
            from ray.util.queue import Queue
            from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy
        except ImportError:
            raise DctError(RAY_MISSING) from None
        self.ray = ray
        self.started = False
        if not ray.is_initialized():
            check_ray_token(address)
            try:
                if address == "local":
                    # address="local": a new instance, never a cluster another user started on this machine
                    ray.init(address="local", num_cpus=n_cpus, include_dashboard=False, log_to_driver=False)
                else:
                    ray.init(address=address, log_to_driver=False)
            except ray.exceptions.AuthenticationError:
                raise RayAuthError(f"--ray {address}: the cluster refused the token from {token_source()} "
                                   f"(not this cluster's); {_TOKEN_HOWTO}") from None
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise DctError(f"--ray {address}: cannot start or reach Ray: {error_text(exc)}") from None
            self.started = True
        here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)
        self.events = Queue(actor_options={"num_cpus": 0, "scheduling_strategy": here})
        self.remote = ray.remote(max_calls=1, max_retries=0)(run_job)
        self.lost = _lost_errors(ray)

    def cpus(self) -> int:
        return max(1, int(self.ray.cluster_resources().get("CPU", 1)))

    def submit(self, job: dict):
        return self.remote.options(num_cpus=max(1, int(job.get("threads", 1)))).remote(job, self.events)

    def poll(self, timeout_s: float) -> list:
        from ray.util.queue import Empty

        out = []
        try:
            out.append(self.events.get(timeout=timeout_s))
            size = self.events.size()
            if size:
                out.extend(self.events.get_nowait_batch(size))
        except Empty:
            pass
        return out

    def finished(self, ref) -> tuple[bool, str | None, bool]:
        ready, _ = self.ray.wait([ref], timeout=0)
        if not ready:
            return False, None, False
        try:
            self.ray.get(ref)
        except self.ray.exceptions.TaskCancelledError as exc:
            return True, error_text(exc), False
        except Exception as exc:  # the task died (worker crash, lost node, cancellation)
            return True, error_text(exc), isinstance(exc, self.lost)
        return True, "the Ray task ended without reporting", False

    def cancel(self, ref) -> None:
        self.ray.cancel(ref, force=False)

    def kill(self, ref) -> None:
        self.ray.cancel(ref, force=True)

    def close(self) -> None:
        try:
            self.ray.kill(self.events.actor)
        finally:
            if self.started:
                self.ray.shutdown()
