"""The paper's reward (eq. 15-16) as a pure function of the true state."""

from __future__ import annotations

import numpy as np

from dct.core.recipe import PlatoonConfig, RewardConfig


def jerk_term(accel_prev_mps2: np.ndarray, accel_mps2: np.ndarray, cfg: PlatoonConfig) -> np.ndarray:
    """(Δacc/Δt)² normalised by ((u_max - u_min)/Δt)², so a full-range swing in one step costs 1."""
    jerk = (accel_mps2 - accel_prev_mps2) / cfg.dt_s
    scale = (cfg.accel_max_mps2 - cfg.accel_min_mps2) / cfg.dt_s
    return (jerk / scale) ** 2


def reward(
    spacing_error_m: np.ndarray, speed_error_mps: np.ndarray, accel_prev_mps2: np.ndarray,
    accel_mps2: np.ndarray, gap_m: np.ndarray, platoon: PlatoonConfig, weights: RewardConfig,
) -> np.ndarray:
    """r = -(w1 e_p² + w2 e_v² + w3 jerk + w4 ReLU(d_safe - gap)) per vehicle (same shape as the inputs)."""
    safety = np.maximum(platoon.d_safe_m - gap_m, 0.0)
    return -(
        weights.w_gap * spacing_error_m**2
        + weights.w_speed * speed_error_mps**2
        + weights.w_jerk * jerk_term(accel_prev_mps2, accel_mps2, platoon)
        + weights.w_safe * safety
    )
