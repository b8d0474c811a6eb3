"""What one vector-env step produces, as stacked arrays: the env writes it, the recorder and analysis read it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dct.core.errors import PhysicsDiverged


@dataclass(frozen=True)
class StepArrays:
    """Everything one vector-env step logs, as stacked arrays (E envs, N vehicles)."""

    episode: np.ndarray  # (E,) int
    step: np.ndarray  # (E,) int, step index within the episode after this step
    t_s: np.ndarray  # (E,)
    position_m: np.ndarray  # (E, N)
    speed_mps: np.ndarray  # (E, N)
    accel_mps2: np.ndarray  # (E, N)
    command_mps2: np.ndarray  # (E, N) (leader: its own profile acceleration)
    gap_m: np.ndarray  # (E, N) nan for the leader
    spacing_error_m: np.ndarray  # (E, N) nan for the leader
    speed_error_mps: np.ndarray  # (E, N) nan for the leader
    reward: np.ndarray  # (E, N) nan for the leader
    collided: np.ndarray  # (E,) bool
    delay_ms: np.ndarray  # (E, N, N) nan: nothing held
    dropped: np.ndarray  # (E, N, N) bool
    adjacency: np.ndarray  # (E, N, N) {0,1}
    sinr_db: np.ndarray | None = None  # (E, N, N) nan where not modelled
    active: np.ndarray | None = None  # (E,) bool: which envs to log (None: all)
    safety_delta_mps2: np.ndarray | None = None  # (E, N) safety layer's change of u, nan leader; None: off


_STATE_FIELDS = ("position_m", "speed_mps", "accel_mps2", "command_mps2")


_SMALL = 256  # states up to this many numbers are summed as Python floats: no numpy call per array


def _state_total(arrays: StepArrays) -> float:
    """The sum of every vehicle state of the step: finite exactly when each state is (or overflowed).

    Python's float sum of a small step's few numbers costs a fraction of four numpy reductions and their
    error-state guard, and it neither warns nor raises on an overflow or on inf - inf."""
    p, v, a, u = arrays.position_m, arrays.speed_mps, arrays.accel_mps2, arrays.command_mps2
    if p.size + v.size + a.size + u.size <= _SMALL:  # one list, one sum: no generator per array
        return sum(p.ravel().tolist() + v.ravel().tolist() + a.ravel().tolist() + u.ravel().tolist())
    with np.errstate(over="ignore", invalid="ignore"):
        return float(p.sum() + v.sum() + a.sum() + u.sum())


def first_nonfinite(arrays: StepArrays) -> str | None:
    """Where the first NaN or infinite vehicle state of this step is ("env 0 episode 3 step 17: vehicle 2
    speed_mps = nan"), or None when every state is finite. Logged envs only (`active`)."""
    # the common case in one sum: a NaN or an infinity makes it non-finite (so does an overflow of huge
    # finite values, which the exact search below then clears)
    if math.isfinite(_state_total(arrays)):
        return None
    active = np.ones(arrays.episode.shape[0], bool) if arrays.active is None else arrays.active
    for name in _STATE_FIELDS:
        bad = ~np.isfinite(getattr(arrays, name)) & active[:, None]
        if bad.any():
            e, i = (int(x) for x in np.argwhere(bad)[0])
            value = getattr(arrays, name)[e, i]
            return (f"env {e} episode {int(arrays.episode[e])} step {int(arrays.step[e])}: "
                    f"vehicle {i} {name} = {value}")
    return None


def with_active(arrays: StepArrays, active: np.ndarray) -> StepArrays:
    """`arrays` with `active` replaced (the same arrays otherwise, not copied): dataclasses.replace
    without its field-by-field re-initialisation, which costs more than the rest of an eval step's loop."""
    new = object.__new__(StepArrays)
    new.__dict__.update(arrays.__dict__)
    new.__dict__["active"] = active
    return new


def raise_if_diverged(arrays: StepArrays, where: str = "") -> None:
    """Raise PhysicsDiverged naming the first non-finite vehicle state of this step (`where` adds context,
    e.g. the eval seed); train and eval stop the episode there."""
    diverged = first_nonfinite(arrays)
    if diverged:
        context = f" ({where})" if where else ""
        raise PhysicsDiverged(f"the simulation diverged at {diverged}{context}: the episode stopped there")
