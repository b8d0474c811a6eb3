"""LQR-CACC: a discrete-time LQR on the follower's error model, run distributed over the V2V channel.

The error model of one follower i (the discrete CAV model of `dct.platoon.dynamics.step_vehicles`,
docs/model-choices.md) has the state

    x = [e, e_v, a_i, a_{i-1}]

with e = gap - (d0 + h v_i) the CTHP spacing error, e_v = v_{i-1} - v_i, a_i the own acceleration
(first-order lag tau) and a_{i-1} the predecessor's acceleration, modelled as a stable first-order
Gauss-Markov process a' = rho a (the predecessor is not ours to command: rho < 1 keeps the pair
stabilisable and says how long a received acceleration is expected to persist). The gain minimises

    J = sum_k  x_k' Q x_k + r u_k^2,   Q = diag(q_spacing, q_speed, q_accel, 0)

which with q_spacing = q_speed = 1 is the per-step S_i of eq. 18 plus an input penalty. Each follower
applies u = -K x to what it knows: its own state, the radar gap and relative speed, and the
predecessor's acceleration from the newest V2V sample (zero-order hold over its age). Without a fresh
sample (the switch rule of dct/controllers/cacc.py, `degraded_mask`) it drives its degraded mode: `acc`,
the ACC fallback law; or `kalman` (Ploeg et al., IEEE T-ITS 16(1), 2015), the same gain with a_{i-1}
replaced by the radar Kalman estimate (dct/controllers/kalman.py), run every step so that it has
converged when the radio goes quiet.

The centralised model (`platoon_error_model`) stacks every follower's [e, e_v, a] with the leader's
acceleration; the oracle-lqr reference applies its gain to the true state of the whole platoon.

References
----------
B. D. O. Anderson and J. B. Moore, *Optimal Control: Linear Quadratic Methods*, Prentice Hall, 1990
(the discrete-time regulator and its Riccati equation).
J. Ploeg, N. van de Wouw and H. Nijmeijer, "Lp string stability of cascaded systems: application to
vehicle platooning", IEEE Transactions on Control Systems Technology 22(2), 786-793, 2014 (the error
state with the predecessor's acceleration as the coupling input).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from dct.controllers.adjacency import received_adjacency
from dct.controllers.cacc import Degradable, degraded_mask
from dct.core.errors import RecipeError
from dct.core.recipe import PlatoonConfig
from dct.methods import LqrCaccConfig, OracleLqrConfig
from dct.platoon.dynamics import desired_gap_m, tracking_errors
from dct.platoon.observe import A, Observation, fresh


def follower_error_model(
    dt_s: float, tau_s: float, headway_s: float, pred_accel_decay: float
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of one follower's error state [e, e_v, a_i, a_{i-1}] for the discrete model of eq. 1.

    v' = v + dt a, p' = p + dt v', a' = (1 - dt/tau) a + dt/tau u, so over one step the gap changes by
    dt (e_v + dt (a_{i-1} - a_i)) and the desired gap by h dt a_i.
    """
    lag = dt_s / tau_s
    a = np.array([
        [1.0, dt_s, -dt_s * dt_s - headway_s * dt_s, dt_s * dt_s],
        [0.0, 1.0, -dt_s, dt_s],
        [0.0, 0.0, 1.0 - lag, 0.0],
        [0.0, 0.0, 0.0, pred_accel_decay],
    ])  # fmt: skip
    b = np.array([[0.0], [0.0], [lag], [0.0]])
    return a, b


def platoon_error_model(
    n_followers: int, dt_s: float, tau_s: float | np.ndarray, headway_s: float, leader_accel_decay: float
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the whole platoon: [e_1, e_v1, a_1, ..., e_M, e_vM, a_M, a_0], inputs u_1..u_M; tau_s is
    one lag for every follower or each follower's own (M,)."""
    m = n_followers
    lags = np.broadcast_to(dt_s / np.asarray(tau_s, dtype=np.float64), (m,))
    n = 3 * m + 1
    a = np.zeros((n, n))
    b = np.zeros((n, m))
    lead = n - 1
    for i in range(m):
        e, ev, acc = 3 * i, 3 * i + 1, 3 * i + 2
        pred_acc = lead if i == 0 else 3 * (i - 1) + 2
        a[e, e], a[e, ev], a[e, acc] = 1.0, dt_s, -dt_s * dt_s - headway_s * dt_s
        a[e, pred_acc] += dt_s * dt_s
        a[ev, ev], a[ev, acc] = 1.0, -dt_s
        a[ev, pred_acc] += dt_s
        a[acc, acc] = 1.0 - lags[i]
        b[acc, i] = lags[i]
    a[lead, lead] = leader_accel_decay
    return a, b


def dlqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete-time LQR: the gain K of u = -K x minimising sum x'Qx + u'Ru subject to x' = Ax + Bu.

    Parameters
    ----------
    a : (n, n) state matrix
    b : (n, m) input matrix
    q : (n, n) state weight, symmetric positive semidefinite
    r : (m, m) input weight, symmetric positive definite

    Returns
    -------
    k : (m, n) gain, K = (R + B'PB)^-1 B'PA
    p : (n, n) stabilising solution of the discrete algebraic Riccati equation
        P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q
    poles : (n,) closed-loop eigenvalues of A - BK

    Raises RecipeError when the Riccati equation has no stabilising solution (the weights or the model
    make the pair unstabilisable).
    """
    try:
        p = scipy.linalg.solve_discrete_are(a, b, q, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RecipeError(f"LQR: the Riccati equation has no stabilising solution ({exc})") from None
    k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    poles = np.linalg.eigvals(a - b @ k)
    if not np.all(np.isfinite(k)) or np.max(np.abs(poles)) >= 1.0:
        raise RecipeError("LQR: the closed loop is not stable for these weights")
    return k, p, poles


def follower_gain(cfg: LqrCaccConfig, platoon: PlatoonConfig) -> np.ndarray:
    """The (4,) gain row of lqr-cacc for this platoon: u = -K [e, e_v, a_i, a_{i-1}]."""
    a, b = follower_error_model(platoon.dt_s, platoon.tau_s, platoon.headway_s, cfg.pred_accel_decay)
    q = np.diag([cfg.q_spacing, cfg.q_speed, cfg.q_accel, 0.0])
    k, _, _ = dlqr(a, b, q, np.array([[cfg.r_input]]))
    return k[0]


def lqr_law(gain: np.ndarray, state: np.ndarray) -> np.ndarray:
    """u = -K x for a batch of error states (..., 4) -> (...)."""
    return -(state @ gain)


class LqrCacc(Degradable):
    """lqr-cacc: u = -K [e, e_v, a_i, a_{i-1}] on radar and the held V2V acceleration, degraded when stale.

    K comes from `follower_gain` (the discrete Riccati equation, computed once). The predecessor's
    acceleration is the newest held sample's (a zero-order hold over its age, which is what a constant-
    acceleration extrapolation gives for the acceleration itself); a sample older than max_age_ms (or
    none) hands the follower to its degraded mode: the ACC fallback, or u = -K [e, e_v, a_i, â_{i-1}].
    """

    def __init__(self, cfg: LqrCaccConfig, platoon: PlatoonConfig):
        super().__init__(cfg, platoon)
        self.gain = follower_gain(cfg, platoon)

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        p = self.platoon
        speed, accel = obs.speed_mps[:, 1:], obs.accel_mps2[:, 1:]
        pred, pred_age, pred_avail = obs.from_sender(-1)
        ok = ~degraded_mask(fresh(pred_avail, pred_age, self.cfg.max_age_ms))
        a_pred = self._feed_forward(obs, np.nan_to_num(pred[..., A]), ok)
        gap_err = obs.radar_gap_m[:, 1:] - desired_gap_m(speed, p)
        u = lqr_law(self.gain, np.stack([gap_err, obs.radar_rel_speed_mps[:, 1:], accel, a_pred], axis=-1))
        return self._degrade(obs, u, ok), received_adjacency(obs.n_envs, obs.n_vehicles, {-1: ok})


def platoon_gain(cfg: OracleLqrConfig, platoon: PlatoonConfig, tau_s: np.ndarray | None = None) -> np.ndarray:
    """The (M, 3M+1) centralised gain of oracle-lqr for a platoon of M = n_vehicles - 1 followers whose lags
    are tau_s (M,) (None: platoon.tau_s for all)."""
    m = platoon.n_vehicles - 1
    tau = platoon.tau_s if tau_s is None else tau_s
    a, b = platoon_error_model(m, platoon.dt_s, tau, platoon.headway_s, cfg.leader_accel_decay)
    q = np.zeros(3 * m + 1)
    q[0 : 3 * m : 3], q[1 : 3 * m : 3] = 1.0, 1.0
    k, _, _ = dlqr(a, b, np.diag(q), cfg.r_input * np.eye(m))
    return k


def platoon_state(obs: Observation, platoon: PlatoonConfig) -> np.ndarray:
    """The true centralised error state (E, 3M+1) from every vehicle's own state (perfect information)."""
    _, spacing, speed_err = tracking_errors(obs.position_m, obs.speed_mps, platoon)
    accel = obs.accel_mps2
    per_follower = np.stack([spacing[:, 1:], speed_err[:, 1:], accel[:, 1:]], axis=-1).reshape(obs.n_envs, -1)
    return np.concatenate([per_follower, accel[:, :1]], axis=1)


class OracleLqr:
    """oracle-lqr: the causal centralised LQR with perfect information (the value of perfect communication).

    Every follower's command is the centralised gain applied to the true state of the whole platoon,
    read without delay or loss (it ignores the channel: its adjacency marks every predecessor as used).
    Where the lags differ per vehicle, the episode driver hands each follower's lag of the episode over
    (`lags`) and each platoon gets the gain of its own model. Not deployable; a reference for what a
    causal controller can do with full knowledge of the present.
    """

    wants_lags = True

    def __init__(self, cfg: OracleLqrConfig, platoon: PlatoonConfig):
        if platoon.n_vehicles < 2:
            raise RecipeError("oracle-lqr needs at least one follower")
        self.cfg, self.platoon = cfg, platoon
        self.gain = platoon_gain(cfg, platoon)
        self._gains: np.ndarray | None = None  # (E, M, 3M+1) per platoon, where its lags are not all tau_s

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        if env_mask is None:
            self._gains = None

    def lags(self, tau_s: np.ndarray) -> None:
        """Each follower's driveline lag (E, M) in the episodes about to run: one Riccati solve per platoon
        whose lags differ from platoon.tau_s (the nominal gain serves the others, unchanged)."""
        tau = np.asarray(tau_s, dtype=np.float64)
        if np.all(tau == self.platoon.tau_s):
            self._gains = None
            return
        self._gains = np.stack([self.gain if np.all(row == self.platoon.tau_s) else platoon_gain(self.cfg, self.platoon, row)
                                for row in tau])  # fmt: skip

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        state = platoon_state(obs, self.platoon)
        u = -(state @ self.gain.T) if self._gains is None else -np.einsum("ekn,en->ek", self._gains, state)
        every = np.ones((obs.n_envs, obs.n_vehicles - 1), dtype=bool)
        return u, received_adjacency(obs.n_envs, obs.n_vehicles, {-1: every})
