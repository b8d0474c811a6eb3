"""Names the CLI offers as choices, in a module that imports nothing: building `dct --help` (and every
command's options) reads them without loading numpy or the recipe models that dct.analysis.metrics needs."""

from __future__ import annotations

# the keys of dct.analysis.metrics.METRICS, in its order (tests/test_fast_face.py holds the two equal)
METRIC_NAMES = (
    "string_stability", "comfort", "rms_spacing_error_m", "max_abs_spacing_error_m", "min_gap_m", "min_ttc_s",
    "collisions", "rms_jerk_mps3", "l2_gain", "episode_return", "safety_intervention_rate",
    "safety_mean_delta_mps2",
)
STATS = ("mean", "iqm")  # how dct compare aggregates seeds in a cell

# dct stress --blackout's choices (dct.loops.blackout.BLACKOUT_CASES and EPISODE_SETS hold what each means)
BLACKOUT_CASE_NAMES: tuple[str, ...] = ("total", "brake-blackout", "outage-5s", "loss50", "loss90")
EPISODE_SET_NAMES: tuple[str, ...] = ("test", "brake")

