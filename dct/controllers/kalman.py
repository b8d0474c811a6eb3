"""Radar-only estimate of the predecessor's acceleration: a Kalman filter per follower (Ploeg et al. 2015).

J. Ploeg, E. Semsar-Kazerooni, G. Lijster, N. van de Wouw, J. van Nunen, "Graceful Degradation of
Cooperative Adaptive Cruise Control", IEEE Transactions on Intelligent Transportation Systems 16(1),
pp. 488-497, 2015. When V2V packets stop, the follower estimates the predecessor's acceleration from
what its own radar measures (gap and relative speed) and uses the estimate as the feed-forward of its
CACC law.

State per follower x = [gap d, relative speed Δv = v_{i-1} - v_i, predecessor acceleration a_{i-1}]:

    ḋ = Δv,   Δv̇ = a_{i-1} - a_i,   ȧ_{i-1} = -a_{i-1} / τ_m + w      (Singer manoeuvre model)

a_i (the follower's own acceleration, measured) is the known input, w white jerk noise of standard
deviation `jerk_std_mps3`; the radar measures z = [d, Δv] with independent noise. The transition is the
exact discretisation over one control step; the process noise uses the constant-acceleration (white-jerk)
covariance, which is the Singer one to first order in dt / τ_m.

The filter functions are pure and batched over any leading axes: x (..., 3), P (..., 3, 3).
"""

from __future__ import annotations

import math

import numpy as np

from dct.platoon.observe import Observation

GAP, REL_SPEED, ACCEL = range(3)
INITIAL_ACCEL_STD_MPS2 = 3.0  # nothing is known of the predecessor's acceleration at the first sample: ± the limit
_H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # the radar measures gap and relative speed


def singer_model(dt_s: float, maneuver_time_s: float, jerk_std_mps3: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F (3, 3), B (3,), Q (3, 3)) of one step: x' = F x + B a_i + noise of covariance Q."""
    alpha = 1.0 / maneuver_time_s
    phi = math.exp(-alpha * dt_s)
    c1 = (1.0 - phi) / alpha  # ∫ of the decaying acceleration over the step
    c2 = (alpha * dt_s - 1.0 + phi) / alpha**2  # its double integral
    f = np.array([[1.0, dt_s, c2], [0.0, 1.0, c1], [0.0, 0.0, phi]])
    b = np.array([-0.5 * dt_s**2, -dt_s, 0.0])
    q = jerk_std_mps3**2 * np.array([
        [dt_s**5 / 20, dt_s**4 / 8, dt_s**3 / 6],
        [dt_s**4 / 8, dt_s**3 / 3, dt_s**2 / 2],
        [dt_s**3 / 6, dt_s**2 / 2, dt_s],
    ])
    return f, b, q


def measurement_cov(gap_std_m: float, rel_speed_std_mps: float) -> np.ndarray:
    """R (2, 2) of the radar's gap and relative-speed noise."""
    return np.diag([gap_std_m**2, rel_speed_std_mps**2])


def kf_init(z: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The state at a first measurement z (..., 2): measured gap and relative speed, zero acceleration."""
    x = np.zeros((*z.shape[:-1], 3))
    x[..., :2] = z
    p = np.zeros((*z.shape[:-1], 3, 3))
    p[..., GAP, GAP], p[..., REL_SPEED, REL_SPEED] = r[0, 0], r[1, 1]
    p[..., ACCEL, ACCEL] = INITIAL_ACCEL_STD_MPS2**2
    return x, p


def kf_predict(x: np.ndarray, p: np.ndarray, f: np.ndarray, b: np.ndarray, own_accel_mps2: np.ndarray,
               q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One time update: x' = F x + B a_i, P' = F P Fᵀ + Q (a_i (...) the follower's own acceleration)."""
    x_next = x @ f.T + own_accel_mps2[..., None] * b
    p_next = f @ p @ f.T + q
    return x_next, p_next


def kf_update(x: np.ndarray, p: np.ndarray, z: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One measurement update with z (..., 2) = [gap, relative speed]; Joseph form keeps P symmetric PSD."""
    innovation = z - x @ _H.T
    s = _H @ p @ _H.T + r
    gain = p @ _H.T @ np.linalg.inv(s)  # (..., 3, 2)
    x_next = x + (gain @ innovation[..., None])[..., 0]
    i_kh = np.eye(3) - gain @ _H
    p_next = i_kh @ p @ np.swapaxes(i_kh, -1, -2) + gain @ r @ np.swapaxes(gain, -1, -2)
    return x_next, p_next


class PredecessorAccelEstimator:
    """The filter state of every (env, follower), advanced once per control step from the radar.

    An env starts (or restarts) its filter at its first observation after `reset`, and whenever its
    step within the episode goes backwards (a new episode); a second call at the same step returns the
    same estimate without filtering twice.
    """

    def __init__(self, cfg, dt_s: float):
        self.f, self.b, self.q = singer_model(dt_s, cfg.maneuver_time_s, cfg.jerk_std_mps3)
        self.r = measurement_cov(cfg.gap_std_m, cfg.rel_speed_std_mps)
        self.x: np.ndarray | None = None  # (E, N-1, 3)
        self.p: np.ndarray | None = None  # (E, N-1, 3, 3)
        self.last_step: np.ndarray | None = None  # (E,) step of the last filtered observation, -1: none
        self.own_accel: np.ndarray | None = None  # (E, N-1) a_i at that step: the input over the next step

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        m = n_vehicles - 1
        if self.x is None or self.x.shape[:2] != (n_envs, m) or env_mask is None:
            self.x, self.p = np.zeros((n_envs, m, 3)), np.zeros((n_envs, m, 3, 3))
            self.last_step = np.full(n_envs, -1)
            self.own_accel = np.zeros((n_envs, m))
        else:
            self.last_step[np.asarray(env_mask, dtype=bool)] = -1

    def estimate(self, obs: Observation) -> np.ndarray:
        """The estimated acceleration of every follower's predecessor now, (E, N-1) m/s²."""
        if self.x is None or self.x.shape[:2] != (obs.n_envs, obs.n_vehicles - 1):
            self.reset(obs.n_envs, obs.n_vehicles)
        z = np.stack([obs.radar_gap_m[:, 1:], obs.radar_rel_speed_mps[:, 1:]], axis=-1)
        step = np.asarray(obs.step)
        start = (self.last_step < 0) | (step < self.last_step)
        advance = ~start & (step > self.last_step)
        x0, p0 = kf_init(z, self.r)
        xp, pp = kf_predict(self.x, self.p, self.f, self.b, self.own_accel, self.q)
        xu, pu = kf_update(xp, pp, z, self.r)
        self.x = np.where(start[:, None, None], x0, np.where(advance[:, None, None], xu, self.x))
        self.p = np.where(start[:, None, None, None], p0, np.where(advance[:, None, None, None], pu, self.p))
        moved = start | advance
        self.own_accel = np.where(moved[:, None], obs.accel_mps2[:, 1:], self.own_accel)
        self.last_step = np.where(moved, step, self.last_step)
        return self.x[..., ACCEL].copy()
