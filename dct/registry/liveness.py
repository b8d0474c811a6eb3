"""Whether the process a record names (pid + host) still runs, and the per-run writer lock that
answers it for sure on this host: an OS file lock the writer holds for its whole life."""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import time
from pathlib import Path

from dct.core.errors import DctError
from dct.core.safeload import load_json

LOCK_FILE = ".lock"
# A reader probing a lock (dct runs) holds it for microseconds; a writer retries this long before it
# concludes that another writer holds it.
_ACQUIRE_RETRY_S = 0.5


class RunLocked(DctError):
    """Another live process writes this run (the message names its pid and host)."""

    exit_code = 2


def pid_alive(pid: object, host: object) -> bool:
    """True when `pid` is a live process on this host. A record from another host, or with no usable
    pid (missing, not a positive int), is not known to be alive: False."""
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0 or host != socket.gethostname():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    except (OSError, OverflowError):
        return False
    return True


def this_process() -> dict:
    """The pid and host a record stores so that pid_alive can answer later."""
    return {"pid": os.getpid(), "host": socket.gethostname()}


class RunLock:
    """An exclusive flock on <run>/.lock, held until release() (or the process dies: the OS frees it,
    so a SIGKILLed writer never leaves a run locked). Usable as a context manager."""

    def __init__(self, fd: int, path: Path):
        self.fd: int | None = fd
        self.path = path

    def release(self) -> None:
        if self.fd is not None:
            fd, self.fd = self.fd, None
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    @property
    def held(self) -> bool:
        return self.fd is not None

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _open_lock_file(path: Path, flags: int) -> int:
    try:
        return os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise DctError(f"{path} is a symlink: refusing to lock through it") from None
        raise DctError(f"cannot open the lock file {path}: {exc.strerror}") from None


def lock_holder(run_dir: Path) -> dict:
    """What the lock file says about its holder (pid, host, since); {} when unreadable."""
    try:
        data = load_json((Path(run_dir) / LOCK_FILE).read_bytes(), LOCK_FILE, ValueError)
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def acquire_run_lock(run_dir, what: str = "run") -> RunLock:
    """Take the writer lock of a run (its folder, or a registry Run) or raise RunLocked naming the live
    writer; `with acquire_run_lock(run): ...` holds it for the block. The holder's pid, host and start
    time are written into the lock file (for the message a second writer gets)."""
    run_dir = Path(getattr(run_dir, "dir", run_dir))
    path = run_dir / LOCK_FILE
    fd = _open_lock_file(path, os.O_RDWR | os.O_CREAT)
    deadline = time.monotonic() + _ACQUIRE_RETRY_S
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            if time.monotonic() < deadline:
                time.sleep(0.02)
                continue
            os.close(fd)
            holder = lock_holder(run_dir)
            who = f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}"
            raise RunLocked(
                f"{what} {run_dir.name} is being written by {who} (since {holder.get('since', '?')}); "
                "wait for it to finish or stop that process"
            ) from None
    from dct.registry.clock import now_iso

    record = json.dumps({**this_process(), "since": now_iso()}).encode()
    os.ftruncate(fd, 0)
    os.pwrite(fd, record, 0)
    return RunLock(fd, path)


def lock_state(run_dir: Path) -> bool | None:
    """True: a live process holds the run's lock; False: the lock is free; None: the run has no lock
    file (written by an older dct, or before its writer started), so only pid and heartbeat can tell."""
    path = Path(run_dir) / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return None
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)
