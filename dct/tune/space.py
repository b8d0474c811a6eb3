"""Search ranges of every gain and weight of the classical controllers (the one place they are declared).

Each range contains the controller's default (trial 0 of every study is the default) and stays inside
the bounds its recipe field validates. Paths are dotted recipe keys.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dct.methods import (
    DEGRADED_ACC,
    DEGRADED_KALMAN,
    METHODS,
    AccConfig,
    DcaccConfig,
    DmpcCaccConfig,
    DwocConfig,
    LqrCaccConfig,
    PathCaccConfig,
    PloegCaccConfig,
)


@dataclass(frozen=True)
class Param:
    """One tuned recipe field: `path` in the recipe, its range, log scale, integer-valued."""

    path: str
    low: float
    high: float
    log: bool = False
    integer: bool = False


def _fallback(prefix: str = "algo.fallback") -> tuple[Param, ...]:
    """The ACC law's gains (ACC itself, and the fallback of every V2V controller)."""
    return (Param(f"{prefix}.kp", 0.05, 1.5, log=True), Param(f"{prefix}.kv", 0.1, 2.5, log=True))


def _kalman(prefix: str = "algo.kalman") -> tuple[Param, ...]:
    """The radar Kalman filter's noise model (dCACC, and the `kalman` degraded mode of the V2V controllers)."""
    return (
        Param(f"{prefix}.jerk_std_mps3", 0.2, 20.0, log=True),
        Param(f"{prefix}.maneuver_time_s", 0.2, 20.0, log=True),
        Param(f"{prefix}.gap_std_m", 0.01, 2.0, log=True),
        Param(f"{prefix}.rel_speed_std_mps", 0.01, 2.0, log=True),
    )


def _switched() -> tuple[Param, ...]:
    """What every V2V controller with the switch rule shares: the age at which it degrades, and both degraded
    modes (space_for keeps the one a recipe drives)."""
    # max_age_ms stops at 500 ms: the recipes' channel.max_age_ms drops older samples before any controller sees them
    return (Param("algo.max_age_ms", 50.0, 500.0), *_fallback(), *_kalman())


_BY_SECTION: dict[type, tuple[Param, ...]] = {
    AccConfig: _fallback("algo"),
    PathCaccConfig: (
        Param("algo.c1", 0.0, 1.0),
        Param("algo.xi", 0.5, 3.0),
        Param("algo.omega_n", 0.2, 3.0, log=True),
        *_switched(),
    ),
    PloegCaccConfig: (
        Param("algo.kp", 0.05, 1.5, log=True),
        Param("algo.kd", 0.1, 2.5, log=True),
        *_switched(),
    ),
    LqrCaccConfig: (
        Param("algo.q_speed", 0.1, 10.0, log=True),
        Param("algo.q_accel", 0.0, 1.0),
        Param("algo.r_input", 0.003, 1.0, log=True),
        Param("algo.pred_accel_decay", 0.0, 0.98),
        *_switched(),
    ),
    DmpcCaccConfig: (
        Param("algo.horizon_steps", 5, 40, integer=True),
        Param("algo.q_speed", 0.1, 10.0, log=True),
        Param("algo.r_input", 0.003, 1.0, log=True),
        Param("algo.r_delta", 0.0, 1.0),
        Param("algo.pred_accel_decay", 0.0, 0.98),
        *_switched(),
    ),
    DwocConfig: (
        Param("algo.predecessors", 1, 4, integer=True),
        Param("algo.kp", 0.05, 1.5, log=True),
        Param("algo.kv", 0.1, 2.5, log=True),
        Param("algo.ka", 0.0, 1.0),
        Param("algo.age_scale_ms", 20.0, 1000.0, log=True),
        Param("algo.loss_window_steps", 1, 50, log=True, integer=True),
        Param("algo.hop_decay", 0.05, 1.0),
        *_switched(),
    ),
    DcaccConfig: (
        Param("algo.kp", 0.05, 1.5, log=True),
        Param("algo.kd", 0.1, 2.5, log=True),
        *_kalman(),
    ),
}
# Numeric fields a study leaves at the recipe's value, and why (tests/test_tune.py checks that every numeric
# field of a tunable section is either searched or listed here).
FIXED: dict[type, dict[str, str]] = {
    # scaling every weight of a quadratic cost leaves its minimiser unchanged: q_spacing = 1 fixes the scale
    # and the other weights search the ratios
    LqrCaccConfig: {"algo.q_spacing": "the cost's scale (only the weights' ratios move the gain)"},
    DmpcCaccConfig: {
        "algo.q_spacing": "the cost's scale (only the weights' ratios move the plan)",
        # a hard constraint of the QP, not a weight: tuning it down would trade safety for S_i
        "algo.min_gap_m": "the hard gap constraint of every predicted step",
    },
}
# per method name: the registry says which method's recipe section each range set tunes
SPACES: dict[str, tuple[Param, ...]] = {
    m.name: params for section, params in _BY_SECTION.items() for m in METHODS.values() if m.config is section
}
TUNABLE = tuple(SPACES)


def space_for(algo) -> tuple[Param, ...]:
    """The fields a study of this algo section tunes: its method's space less the degraded mode it does not
    drive (`degraded: acc` leaves the Kalman filter unused, `kalman` the ACC fallback gains)."""
    # under kalman the fallback gains drive nothing, except dmpc-cacc's on a QP that OSQP fails to solve: that
    # never happens on the stress suite in any of its channel conditions (tests/test_yardsticks.py pins the
    # hardest, an emergency brake in a total blackout), so a study there would search gains no trial uses
    unused = {DEGRADED_ACC: ".kalman.", DEGRADED_KALMAN: ".fallback."}.get(getattr(algo, "degraded", None))
    return tuple(p for p in SPACES[algo.name] if unused is None or unused not in p.path)


def round_sig(x: float, digits: int = 4) -> float:
    """x to `digits` significant digits, so a tuned recipe reads 0.4127, not 0.41270318861."""
    if x == 0 or not math.isfinite(x):
        return x
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


def get_path(data: dict, path: str):
    node = data
    for key in path.split("."):
        node = node[key]
    return node


def set_path(data: dict, path: str, value) -> None:
    """Set a dotted key in a nested dict, creating sections on the way (a recipe may omit `fallback`)."""
    keys = path.split(".")
    node = data
    for key in keys[:-1]:
        node = node.setdefault(key, {})
    node[keys[-1]] = value


def with_params(data: dict, params: dict[str, float]) -> dict:
    """A deep copy of a recipe dict with the tuned fields set."""
    import copy

    out = copy.deepcopy(data)
    for path, value in params.items():
        set_path(out, path, value)
    return out


def suggest(trial, space: tuple[Param, ...]) -> dict[str, float]:
    """The recipe values of one Optuna trial (floats rounded to 4 significant digits: what is evaluated is
    what a tuned recipe says)."""
    out: dict[str, float] = {}
    for p in space:
        if p.integer:
            out[p.path] = trial.suggest_int(p.path, int(p.low), int(p.high), log=p.log)
        else:
            out[p.path] = round_sig(trial.suggest_float(p.path, p.low, p.high, log=p.log))
    return out


def defaults(resolved: dict, space: tuple[Param, ...]) -> dict[str, float]:
    """The recipe's own values of the tuned fields (trial 0)."""
    return {p.path: get_path(resolved, p.path) for p in space}
