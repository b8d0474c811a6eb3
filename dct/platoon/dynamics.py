"""Batched linear CAV model (eq. 1), CTHP spacing (eq. 2-3), multi-hop errors (eq. 4) and limits."""

from __future__ import annotations

import numpy as np

from dct.core.recipe import PlatoonConfig

# the rear of the platoon starts this far from the start of the road (env layout, SUMO road, road check)
START_MARGIN_M = 20.0


def clip_command(command_mps2: np.ndarray, cfg: PlatoonConfig) -> np.ndarray:
    return np.clip(command_mps2, cfg.accel_min_mps2, cfg.accel_max_mps2)


def step_vehicles(
    position_m: np.ndarray, speed_mps: np.ndarray, accel_mps2: np.ndarray, command_mps2: np.ndarray,
    cfg: PlatoonConfig, tau_s: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Euler step of eq. 1 for any array shape; position takes the new speed (SUMO's Euler update).

    tau_s: each vehicle's driveline time constant (broadcast against the state), cfg.tau_s if None."""
    dt = cfg.dt_s
    u = clip_command(command_mps2, cfg)
    speed_next = np.clip(speed_mps + dt * accel_mps2, 0.0, cfg.speed_max_mps)
    lag = dt / (cfg.tau_s if tau_s is None else tau_s)
    accel_next = np.clip((1.0 - lag) * accel_mps2 + lag * u, cfg.accel_min_mps2, cfg.accel_max_mps2)
    position_next = position_m + dt * speed_next
    return position_next, speed_next, accel_next


def lag_step_response(t_s: np.ndarray, command_mps2: float, cfg: PlatoonConfig) -> np.ndarray:
    """Closed form of the discrete first-order lag to a step command from rest: u (1 - (1 - dt/tau)^k)."""
    k = np.round(np.asarray(t_s) / cfg.dt_s)
    return command_mps2 * (1.0 - (1.0 - cfg.dt_s / cfg.tau_s) ** k)


def desired_gap_m(speed_mps: np.ndarray, cfg: PlatoonConfig) -> np.ndarray:
    """CTHP desired bumper-to-bumper gap d0 + h v (eq. 2)."""
    return cfg.standstill_m + cfg.headway_s * speed_mps


def gaps_m(position_m: np.ndarray, cfg: PlatoonConfig) -> np.ndarray:
    """Bumper-to-bumper gap to the predecessor, (..., N); NaN for the leader (index 0)."""
    gap = np.full(position_m.shape, np.nan)
    gap[..., 1:] = position_m[..., :-1] - position_m[..., 1:] - cfg.length_m
    return gap


def tracking_errors(
    position_m: np.ndarray, speed_mps: np.ndarray, cfg: PlatoonConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(gap, spacing error gap - (d0 + h v_i), speed error v_{i-1} - v_i), each (..., N), NaN at the leader."""
    gap = gaps_m(position_m, cfg)
    spacing = gap - desired_gap_m(speed_mps, cfg)
    speed_err = np.full(speed_mps.shape, np.nan)
    speed_err[..., 1:] = speed_mps[..., :-1] - speed_mps[..., 1:]
    spacing[..., 0] = np.nan
    return gap, spacing, speed_err


def multi_hop_desired_m(hops: np.ndarray | int, rear_speed_mps: np.ndarray, cfg: PlatoonConfig) -> np.ndarray:
    """Desired front-to-back distance of a pair |hops| apart (eq. 4): |hops| (d0 + l) + h |hops| v_rear.

    The headway term uses the rear vehicle's own speed for every hop, which is what the rear vehicle
    knows (the speeds in between are not received); it equals the sum of the CTHP gaps of eq. 2 when
    the vehicles in between drive at the rear vehicle's speed. Unlike the paper (which drops d0 and l as
    uniform), d0 and l of each hop are kept so that the error is zero at the CTHP equilibrium.
    """
    return hops * (cfg.standstill_m + cfg.length_m) + cfg.headway_s * hops * rear_speed_mps


def multi_hop_spacing_error_m(
    front_position_m: np.ndarray, rear_position_m: np.ndarray, hops: np.ndarray | int, rear_speed_mps: np.ndarray,
    cfg: PlatoonConfig,
) -> np.ndarray:
    """Eq. 4: front minus back position minus the multi-hop desired distance (see multi_hop_desired_m).

    Used by the eq. 17 features (every candidate pair) and by DWOC (each predecessor).
    """
    return front_position_m - rear_position_m - multi_hop_desired_m(hops, rear_speed_mps, cfg)


def collided(gap_m: np.ndarray) -> np.ndarray:
    """A collision is a bumper-to-bumper gap <= 0 of any follower; (..., N) -> (...)."""
    return np.any(gap_m[..., 1:] <= 0.0, axis=-1)
