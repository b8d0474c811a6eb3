"""Which implementation runs the per-step mailbox and C-V2X arithmetic: the numpy reference or numba.

The numba kernels (dct.channel.numba_kernels) compute the same numbers bit for bit (tests/test_kernel.py
holds them to it); they only take less time. numba is optional (the `fast` extra), so this module never
imports it at import time.
"""

from __future__ import annotations

from dct.core.errors import DctError

NUMPY, NUMBA = "numpy", "numba"


class KernelUnavailable(DctError):
    """sim.kernel names numba and numba does not import."""

    exit_code = 2


def numba_importable() -> bool:
    """True when numba imports (a broken install counts as absent)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_kernel(kernel: str | None) -> str:
    """The kernel to run: `kernel` as given, or numba when it imports and numpy otherwise for None.

    Raises KernelUnavailable for an explicit numba that does not import.
    """
    if kernel is None:
        return NUMBA if numba_importable() else NUMPY
    if kernel == NUMBA and not numba_importable():
        raise KernelUnavailable(
            "sim.kernel numba: numba is not installed; pip install 'dct[fast]' or set sim.kernel: numpy"
        )
    return kernel
