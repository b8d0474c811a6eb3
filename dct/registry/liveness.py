"""Whether the process a record names (pid + host) still runs."""

from __future__ import annotations

import os
import socket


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
