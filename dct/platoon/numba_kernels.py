"""numba twins of the env step's vehicle arithmetic: safety filter + lag model, tracking errors + reward, radar.

The numpy references are dct.platoon.safety.filter_command, dynamics.step_vehicles, dynamics.tracking_errors
and reward.reward; the env (dct.loops.env) calls them in this order every step. Each kernel fuses what the
env does with them between two simulator calls, so one call replaces a dozen small numpy operations and
their temporaries. Every float expression repeats its reference's operations in the same order (no
fastmath: no reassociation, no fused multiply-adds), and the min / max / clip helpers keep numpy's NaN
rules, so the results are bit-identical; tests/test_kernel.py holds them to it. Nothing here draws random
numbers. Importing this module imports numba: dct.channel.kernel decides whether to.
"""

from __future__ import annotations

import numba
import numpy as np

_JIT = dict(cache=True, nogil=True)


@numba.njit(**_JIT)
def _maximum(a, b):
    """np.maximum of two floats: NaN propagates (from either side), ties keep the first."""
    return a if (a >= b or a != a) else b


@numba.njit(**_JIT)
def _minimum(a, b):
    """np.minimum of two floats: NaN propagates (from either side), ties keep the first."""
    return a if (a <= b or a != a) else b


@numba.njit(**_JIT)
def _clip(x, low, high):
    """np.clip of a float with scalar bounds: min(max(x, low), high), a NaN x stays NaN."""
    if x != x:
        return x
    y = x if x > low else low
    return y if y < high else high


@numba.njit(**_JIT)
def dynamics_step(command_mps2, clip_command, leader_speed_mps, leader_accel_mps2, step_in_episode, speed_mps,
                  accel_mps2, tau_s, safety_on, obs_gap_m, obs_rel_speed_mps, obs_speed_mps, obs_accel_mps2,
                  dt_s, accel_min_mps2, accel_max_mps2, speed_max_mps, min_gap_m, brake_pred_mps2):
    """VecPlatoonEnv.step up to the simulator: the followers' commands (E, N-1) clipped to the actuator
    limits (unless clip_command is False: the caller clipped them already), capped by the safety filter
    when safety_on (from the observation the command was decided on), the leader's profile acceleration
    as its command, then one lag-model step (eq. 1) with the leader's profile speed and acceleration.

    Returns (command (E, N), speed_next (E, N), accel_next (E, N), safety_delta (E, N), NaN at the leader;
    all NaN when safety is off, and the caller logs None then).
    """
    n_envs, n = speed_mps.shape
    command = np.empty((n_envs, n))
    speed_next = np.empty((n_envs, n))
    accel_next = np.empty((n_envs, n))
    delta = np.full((n_envs, n), np.nan)
    brake_f = -accel_min_mps2
    for e in range(n_envs):
        k = step_in_episode[e] + 1
        for i in range(1, n):
            u = command_mps2[e, i - 1]
            if clip_command:
                u = _clip(u, accel_min_mps2, accel_max_mps2)
            if safety_on:  # safety.command_bound_mps2 and filter_command, per follower
                v, a, tau = obs_speed_mps[e, i], obs_accel_mps2[e, i], tau_s[e, i]
                lag = dt_s / tau
                sn = _clip(v + dt_s * a, 0.0, speed_max_mps)
                vp = _maximum(_maximum(v + obs_rel_speed_mps[e, i], 0.0), 0.0)  # pred speed, then stop_m's own max
                stop_p = _maximum(vp * vp / (2.0 * brake_pred_mps2) - 0.5 * vp * dt_s, 0.0)
                room = obs_gap_m[e, i] + stop_p - min_gap_m - dt_s * sn
                v_eff_max = np.sqrt(2.0 * brake_f * _maximum(room, 0.0))
                anm = accel_min_mps2 + (v_eff_max - sn) / tau
                if sn <= 0.0:
                    anm = _maximum(anm, 0.0)
                bound = (anm - (1.0 - lag) * a) / lag
                if not room >= 0.0:
                    bound = -np.inf
                # a NaN bound (no predecessor seen): the command passes unfiltered
                safe = u if bound != bound else _clip(_minimum(u, bound), accel_min_mps2, accel_max_mps2)
                delta[e, i] = safe - u
                u = safe
            command[e, i] = u
            # dynamics.step_vehicles (it clips the command again, a no-op within the limits)
            uc = _clip(u, accel_min_mps2, accel_max_mps2)
            speed_next[e, i] = _clip(speed_mps[e, i] + dt_s * accel_mps2[e, i], 0.0, speed_max_mps)
            lag = dt_s / tau_s[e, i]
            accel_next[e, i] = _clip((1.0 - lag) * accel_mps2[e, i] + lag * uc, accel_min_mps2, accel_max_mps2)
        command[e, 0] = leader_accel_mps2[e, k]
        speed_next[e, 0] = leader_speed_mps[e, k]
        accel_next[e, 0] = leader_accel_mps2[e, k]
    return command, speed_next, accel_next, delta


@numba.njit(**_JIT)
def radar(position_m, speed_mps, length_m, standstill_m, headway_s):
    """dynamics.tracking_errors: (gap, spacing error, speed error), each (E, N), NaN at the leader."""
    n_envs, n = position_m.shape
    gap = np.empty((n_envs, n))
    spacing = np.empty((n_envs, n))
    speed_err = np.empty((n_envs, n))
    for e in range(n_envs):
        gap[e, 0] = np.nan
        spacing[e, 0] = np.nan
        speed_err[e, 0] = np.nan
        for i in range(1, n):
            g = position_m[e, i - 1] - position_m[e, i] - length_m
            gap[e, i] = g
            spacing[e, i] = g - (standstill_m + headway_s * speed_mps[e, i])
            speed_err[e, i] = speed_mps[e, i - 1] - speed_mps[e, i]
    return gap, spacing, speed_err


@numba.njit(**_JIT)
def step_record(position_m, speed_mps, accel_prev_mps2, accel_mps2, hit, step_in_episode, window_steps,
                decided_available, decided_age_ms, length_m, standstill_m, headway_s, dt_s, accel_min_mps2,
                accel_max_mps2, d_safe_m, w_gap, w_speed, w_jerk, w_safe):
    """What VecPlatoonEnv.step derives after the simulator moved the vehicles: tracking_errors, reward.reward
    (eq. 15-16), the episode counters and the delays the decision was taken on, in one call.

    Returns errors (4, E, N): gap, spacing error, speed error and reward, NaN at the leader; counters
    (2, E): the next step in episode and a copy of it for the record; t_s (E,); flags (2, E) bool:
    terminated (a collision) and truncated (the window exhausted, not collided); and delay_ms (E, N, N):
    the decision's sample ages, NaN where nothing was available. Arrays of one shape and dtype come
    stacked (the caller unpacks them as views): each array a compiled call returns costs a Python call
    of numba's to box it, more than the view.
    """
    gap, spacing, speed_err = radar(position_m, speed_mps, length_m, standstill_m, headway_s)
    n_envs, n = position_m.shape
    r = np.empty((n_envs, n))
    scale = (accel_max_mps2 - accel_min_mps2) / dt_s
    for e in range(n_envs):
        r[e, 0] = np.nan
        for i in range(1, n):
            jerk = (accel_mps2[e, i] - accel_prev_mps2[e, i]) / dt_s
            jerk_norm = jerk / scale
            sp, se = spacing[e, i], speed_err[e, i]
            safety = _maximum(d_safe_m - gap[e, i], 0.0)
            r[e, i] = -(w_gap * (sp * sp) + w_speed * (se * se) + w_jerk * (jerk_norm * jerk_norm) + w_safe * safety)
    errors = np.empty((4, n_envs, n))
    for e in range(n_envs):
        for i in range(n):
            errors[0, e, i] = gap[e, i]
            errors[1, e, i] = spacing[e, i]
            errors[2, e, i] = speed_err[e, i]
            errors[3, e, i] = r[e, i]
    counters = np.empty((2, n_envs), dtype=step_in_episode.dtype)
    t_s = np.empty(n_envs)
    flags = np.empty((2, n_envs), dtype=np.bool_)
    for e in range(n_envs):
        step_next = step_in_episode[e] + 1
        counters[0, e] = step_next
        counters[1, e] = step_next
        t_s[e] = step_next * dt_s
        flags[0, e] = hit[e]
        flags[1, e] = step_next >= window_steps and not hit[e]
    delay_ms = np.where(decided_available, decided_age_ms, np.nan)
    return errors, counters, t_s, flags, delay_ms


@numba.njit(**_JIT)
def observe_state(position_m, speed_mps, accel_mps2, command_mps2, delivered, length_m, standstill_m, headway_s):
    """VecPlatoonEnv._observe's own-state part: copies of the state (the observation must not see later
    writes), the radar gap and relative speed, and the drops ~delivered off the diagonal. Returns state
    (6, E, N): position, speed, acceleration, command, radar gap, relative speed (stacked as step_record's
    errors, for one boxed array instead of six), and dropped (E, N, N)."""
    gap, _, rel_speed = radar(position_m, speed_mps, length_m, standstill_m, headway_s)
    n_envs, n = position_m.shape
    state = np.empty((6, n_envs, n))
    for e in range(n_envs):
        for i in range(n):
            state[0, e, i] = position_m[e, i]
            state[1, e, i] = speed_mps[e, i]
            state[2, e, i] = accel_mps2[e, i]
            state[3, e, i] = command_mps2[e, i]
            state[4, e, i] = gap[e, i]
            state[5, e, i] = rel_speed[e, i]
    dropped = np.empty((n_envs, n, n), dtype=np.bool_)
    for e in range(n_envs):
        for s in range(n):
            for r in range(n):
                dropped[e, s, r] = s != r and not delivered[e, s, r]
    return state, dropped


@numba.njit(**_JIT)
def advance_positions(position_m, speed_next_mps, dt_s, length_m):
    """NumpySimulator.step: positions moved with the new speed, and which envs collided (dynamics.collided
    on the new gaps: some follower's bumper-to-bumper gap <= 0). Returns (position (E, N), hit (E,))."""
    n_envs, n = position_m.shape
    moved = np.empty((n_envs, n))
    hit = np.zeros(n_envs, dtype=np.bool_)
    for e in range(n_envs):
        for i in range(n):
            moved[e, i] = position_m[e, i] + dt_s * speed_next_mps[e, i]
        for i in range(1, n):
            if moved[e, i - 1] - moved[e, i] - length_m <= 0.0:
                hit[e] = True
    return moved, hit
