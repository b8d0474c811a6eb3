"""Worst-case stopping-distance filter on the follower command u, from the local radar gap and speeds only.

The invariant kept at every step (x: front bumper position, b_f = -accel_min, b_p the predecessor's
worst-case deceleration, L the vehicle length):

    x_p + D_p(v_p) - L - min_gap  >=  x_f + D_f(v_f, a_f)

D_p is a lower bound on where the predecessor stops if it brakes at b_p from now, D_f an upper bound
on where the follower stops if it commands accel_min from now, both for the discrete model of
dynamics.step_vehicles (first-order lag, speed clipped at 0, position updated with the new speed):

- predecessor: D_p(v) = max(0, v^2 / (2 b_p) - v dt / 2). Any motion with deceleration <= b_p keeps
  x_p + D_p(v_p) from decreasing (at exactly b_p it is constant), so the invariant needs no
  knowledge of the predecessor's acceleration or intent.
- follower: braking from acceleration a lags towards accel_min, and the lag adds at most
  (a - accel_min) tau of speed, so v_k <= v_eff - b_f k dt with v_eff = v + (a - accel_min) tau;
  the distance to standstill is then <= v_eff^2 / (2 b_f). Commanding accel_min keeps
  x_f + D_f from increasing (needs tau >= dt), so once the invariant holds, braking keeps it: the
  filter is always feasible and the follower stops at least min_gap behind a predecessor that
  stops at b_p. A follower standing with a <= 0 stays standing when braking: D_f = 0 there.

The filter bounds u so that the invariant holds after the step: u <= u_max(gap, v_p, v_f, a_f).
"""

from __future__ import annotations

import numpy as np

from dct.core.recipe import PlatoonConfig, SafetyConfig


def predecessor_stop_m(speed_mps: np.ndarray, brake_mps2: float, dt_s: float) -> np.ndarray:
    """D_p: the least distance a vehicle at `speed_mps` covers to standstill braking at brake_mps2 (discrete)."""
    v = np.maximum(speed_mps, 0.0)
    return np.maximum(v * v / (2.0 * brake_mps2) - 0.5 * v * dt_s, 0.0)


def follower_stop_m(
    speed_mps: np.ndarray, accel_mps2: np.ndarray, cfg: PlatoonConfig, tau_s: np.ndarray | None = None
) -> np.ndarray:
    """D_f: an upper bound on the distance to standstill when commanding accel_min from now (lag included);
    tau_s: the follower's own time constant (cfg.tau_s if None)."""
    brake = -cfg.accel_min_mps2
    tau = cfg.tau_s if tau_s is None else tau_s
    v_eff = np.maximum(speed_mps + (accel_mps2 - cfg.accel_min_mps2) * tau, 0.0)
    # standing with a non-positive acceleration: braking keeps it standing (the lag's speed credit is void)
    return np.where((speed_mps <= 0.0) & (accel_mps2 <= 0.0), 0.0, v_eff * v_eff / (2.0 * brake))


def command_bound_mps2(
    gap_m: np.ndarray, rel_speed_mps: np.ndarray, speed_mps: np.ndarray, accel_mps2: np.ndarray,
    cfg: PlatoonConfig, safety: SafetyConfig, tau_s: np.ndarray | None = None,
) -> np.ndarray:
    """The largest command u that keeps the invariant after this step; -inf where even braking cannot.

    All arrays share one shape (e.g. (E, N-1)): radar gap to the predecessor, its speed minus ours,
    our speed and our actual acceleration, at the instant the command is applied; tau_s (same shape or
    None for cfg.tau_s) is each follower's own driveline time constant, which it knows.
    """
    dt, tau = cfg.dt_s, (cfg.tau_s if tau_s is None else tau_s)
    lag = dt / tau
    brake_f = -cfg.accel_min_mps2
    brake_p = safety.brake_mps2 if safety.brake_mps2 is not None else brake_f
    speed_next = np.clip(speed_mps + dt * accel_mps2, 0.0, cfg.speed_max_mps)
    pred_speed = np.maximum(speed_mps + rel_speed_mps, 0.0)
    # room for the follower's stopping distance once it has moved this step
    room_m = gap_m + predecessor_stop_m(pred_speed, brake_p, dt) - safety.min_gap_m - dt * speed_next
    # D_f(v', a') <= room  <=>  v' + (a' - accel_min) tau <= sqrt(2 b_f room), with a' = (1-lag) a + lag u
    v_eff_max = np.sqrt(2.0 * brake_f * np.maximum(room_m, 0.0))
    accel_next_max = cfg.accel_min_mps2 + (v_eff_max - speed_next) / tau
    # a follower that will stand still may always hold a non-positive acceleration (D_f = 0 there)
    accel_next_max = np.where(speed_next <= 0.0, np.maximum(accel_next_max, 0.0), accel_next_max)
    bound = (accel_next_max - (1.0 - lag) * accel_mps2) / lag
    return np.where(room_m >= 0.0, bound, -np.inf)


def filter_command(
    command_mps2: np.ndarray, gap_m: np.ndarray, rel_speed_mps: np.ndarray, speed_mps: np.ndarray,
    accel_mps2: np.ndarray, cfg: PlatoonConfig, safety: SafetyConfig, tau_s: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(safe command, safe - requested) for commands already within the actuator limits; delta <= 0.

    Where no command keeps the invariant (it was already broken, e.g. by the initial state) the
    follower brakes at the limit: the best it can do.
    """
    bound = command_bound_mps2(gap_m, rel_speed_mps, speed_mps, accel_mps2, cfg, safety, tau_s)
    safe = np.clip(np.minimum(command_mps2, bound), cfg.accel_min_mps2, cfg.accel_max_mps2)
    # the radar sees nothing (NaN) only without a predecessor; leave such commands alone
    safe = np.where(np.isnan(bound), command_mps2, safe)
    return safe, safe - command_mps2


def learner_transition(
    proposed_mps2: np.ndarray, executed_mps2: np.ndarray, delta_mps2: np.ndarray, reward: np.ndarray,
    safety: SafetyConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """(action, reward) a learner stores for a step taken through the filter; all (E, N-1).

    Storing the proposal treats the filter as part of the environment: a deterministic function of
    the state and the proposal, so the MDP stays Markov and the stored action is the one the policy's
    log-probability belongs to. The penalty on the cut gives the critic a reason to prefer proposals
    the filter leaves alone, so the policy does not learn to push against the filter.
    """
    action = proposed_mps2 if safety.learner_action == "proposed" else executed_mps2
    return action, reward - safety.learner_penalty * np.square(delta_mps2)
