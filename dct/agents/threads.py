"""How many torch threads a learner gets (from the cores nobody else is using) and a malloc that keeps its memory."""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import os

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's largest: activations of a batch-256 update are a few MB each
_TRIM_THRESHOLD_BYTES = 256 << 20


def _cores() -> int:
    """Cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def free_cores() -> int:
    """Cores this process may run on minus the runnable load of the last minute (at least 1)."""
    cores = _cores()
    busy = math.ceil(os.getloadavg()[0] - 0.25)  # a core is busy from 0.25 of a runnable process on average
    return max(1, min(cores, cores - busy))


def auto_threads(jobs: int = 1) -> int:
    """Threads for one of `jobs` learners sharing this machine: its share of the cores, no more than are free.

    A thread more than there are free cores costs more than it gives (an update beside a busy core ran
    0.18x as fast at 2 threads as at 1); a sweep with jobs = cores keeps 1 each.
    """
    return max(1, min(_cores() // max(1, jobs), free_cores()))


def keep_freed_memory() -> None:
    """glibc: serve the update's multi-MB activations from the heap instead of fresh mmaps (one page fault per
    4 KiB each time: ~1,700 faults, ~7 % of a DCT-MARL update measured); a no-op where mallopt is missing."""
    name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(name) if name else None
    mallopt = getattr(libc, "mallopt", None)
    if mallopt is not None:
        mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)
        mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES)


def set_torch_threads(threads: int | None = None, jobs: int = 1) -> int:
    """torch.set_num_threads(threads, or auto_threads(jobs) when None) and keep_freed_memory(); returns the count."""
    import torch

    n = auto_threads(jobs) if threads is None else max(1, int(threads))
    torch.set_num_threads(n)
    keep_freed_memory()
    return n
