"""oracle-preview: the perfect-preview centralised optimum of an episode, a lower bound on every controller.

Knowing the leader's whole speed trajectory in advance, one quadratic program per episode chooses every
follower's command sequence u_{i,0..T-1} to minimise the sum over steps k = 1..T and followers i of

    (gap_{i,k} - d0 - h v_{i,k})^2 + (v_{i-1,k} - v_{i,k})^2

which is T x M times the all-CAV mean S_i of eq. 18, subject to the discrete CAV model of eq. 1 (each
follower's own lag tau of the episode, the same Euler step as the simulator), u and acceleration within [accel_min, accel_max], speed within
[0, speed_max] and every gap at least min_gap_m. No causal controller, whatever it receives, can do
better on the same episode: it is a lower bound (up to the solver tolerance) and the optimum of a
relaxation of what every method faces (no channel, no safety filter). Where the lags differ per vehicle
(platoon.tau_range_s) the plan is made with the lags drawn for the episode, which the episode driver
hands over (privileged, as the leader's future is): a plan on the nominal tau_s would not be the
optimum of the platoon that drives it, and not a bound. The plan is then played open loop through the
same environment, so its run is logged and analysed like any other, with the safety filter off for it
(`plays_unfiltered`): the filter is no part of the relaxation, and a plan it capped would be neither the
optimum nor a bound (a slow vehicle behind a fast one is where it would cap one).

Solving: a primal-dual active-set loop over sparse KKT systems finds the exact optimum (it checks the
KKT conditions, so what it returns is the optimum); the bounds bind rarely (a hard start or brake), so it
takes a few rounds. Where it does not settle, OSQP solves the full QP. A QP that fails raises a DctError
naming the episode: a partial bound is never reported as a bound.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg

from dct.controllers.adjacency import received_adjacency
from dct.core.errors import DctError, RecipeError
from dct.core.recipe import PlatoonConfig
from dct.methods import OraclePreviewConfig
from dct.platoon.observe import Observation

_BOUND_SLACK = 1e-9  # a bound met within this is met (round-off of the KKT solve)


@dataclass(frozen=True)
class PreviewSolution:
    """One episode's optimum: commands (T, M) in m/s^2, the objective's all-CAV mean S_i, how it was found."""

    command_mps2: np.ndarray
    mean_s: float
    method: str  # "kkt" (the active-set loop) or "osqp"
    iterations: int  # active-set rounds, or OSQP iterations
    profile: str = ""
    seed: int = 0


def follower_lags(platoon: PlatoonConfig, n_followers: int, tau_s: np.ndarray | None = None) -> np.ndarray:
    """dt / tau of each follower (M,): from tau_s (M,), each follower's lag of the episode, else platoon.tau_s."""
    tau = np.full(n_followers, platoon.tau_s) if tau_s is None else np.asarray(tau_s, dtype=np.float64)
    if tau.shape != (n_followers,):
        raise DctError(f"oracle-preview: {tau.shape} lags for {n_followers} followers")
    return platoon.dt_s / tau


def _qp(
    platoon: PlatoonConfig, leader_position_m: np.ndarray, leader_speed_mps: np.ndarray,
    position_m: np.ndarray, speed_mps: np.ndarray, accel_mps2: np.ndarray, min_gap_m: float,
    tau_s: np.ndarray | None = None,
):
    """The sparse QP in z = [u, q, v, a] (each M x T, follower-major), q = p - p_leader (metres behind).

    leader_*: (T+1,) from the episode's start; position/speed/accel: (M,) the followers' initial state;
    tau_s: (M,) each follower's driveline lag (None: platoon.tau_s for all).
    Returns P, q, the equality system (Aeq, beq), the bound rows (G, lo, hi) and the residual map (C, d)
    whose squared norm is the objective.
    """
    m, t = len(position_m), len(leader_speed_mps) - 1
    dt, lags = platoon.dt_s, follower_lags(platoon, len(position_m), tau_s)
    n = m * t
    iu, iq, iv, ia = 0, n, 2 * n, 3 * n

    def idx(base: int, i: int, k: int) -> int:  # state k is the state after step k (k = 1..T)
        return base + i * t + (k - 1)

    rows, cols, vals, beq = [], [], [], np.zeros(3 * n)
    q0 = position_m - leader_position_m[0]
    for i in range(m):
        lag = lags[i]
        for k in range(1, t + 1):
            r_v, r_a, r_q = 3 * (i * t + k - 1), 3 * (i * t + k - 1) + 1, 3 * (i * t + k - 1) + 2
            # v_k = v_{k-1} + dt a_{k-1}
            rows += [r_v]; cols += [idx(iv, i, k)]; vals += [1.0]  # noqa: E702
            # a_k = (1 - lag) a_{k-1} + lag u_{k-1}
            rows += [r_a, r_a]; cols += [idx(ia, i, k), iu + i * t + k - 1]; vals += [1.0, -lag]  # noqa: E702
            # q_k = q_{k-1} + dt v_k - dt v0_k   (p_k = p_{k-1} + dt v_k, leader's likewise)
            rows += [r_q, r_q]; cols += [idx(iq, i, k), idx(iv, i, k)]; vals += [1.0, -dt]  # noqa: E702
            beq[r_q] = -dt * leader_speed_mps[k]
            if k == 1:
                beq[r_v] = speed_mps[i] + dt * accel_mps2[i]
                beq[r_a] = (1.0 - lag) * accel_mps2[i]
                beq[r_q] += q0[i]
            else:
                rows += [r_v, r_v]; cols += [idx(iv, i, k - 1), idx(ia, i, k - 1)]; vals += [-1.0, -dt]  # noqa: E702
                rows += [r_a]; cols += [idx(ia, i, k - 1)]; vals += [-(1.0 - lag)]  # noqa: E702
                rows += [r_q]; cols += [idx(iq, i, k - 1)]; vals += [-1.0]  # noqa: E702
    aeq = sp.csc_matrix((vals, (rows, cols)), shape=(3 * n, 4 * n))

    # residuals: e_{i,k} = q_{i-1,k} - q_{i,k} - L - d0 - h v_{i,k} (q of the leader is 0), v_{i-1,k} - v_{i,k}
    rows, cols, vals, d = [], [], [], np.zeros(2 * n)
    fixed = platoon.length_m + platoon.standstill_m
    for i in range(m):
        for k in range(1, t + 1):
            r_e, r_s = 2 * (i * t + k - 1), 2 * (i * t + k - 1) + 1
            rows += [r_e, r_e]; cols += [idx(iq, i, k), idx(iv, i, k)]; vals += [-1.0, -platoon.headway_s]  # noqa: E702
            rows += [r_s]; cols += [idx(iv, i, k)]; vals += [-1.0]  # noqa: E702
            if i == 0:
                d[r_s] = -leader_speed_mps[k]
            else:
                rows += [r_e, r_s]; cols += [idx(iq, i - 1, k), idx(iv, i - 1, k)]; vals += [1.0, 1.0]  # noqa: E702
            d[r_e] = fixed
    c = sp.csc_matrix((vals, (rows, cols)), shape=(2 * n, 4 * n))

    # bound rows: u within the command limits, v within [0, speed_max], every gap q_{i-1} - q_i - L >= min_gap.
    # The acceleration needs no row: it is a convex combination of bounded commands (lag <= 1).
    rows, cols, vals = list(range(2 * n)), [*range(iu, iu + n), *range(iv, iv + n)], [1.0] * (2 * n)
    lo = [np.full(n, platoon.accel_min_mps2), np.zeros(n)]
    hi = [np.full(n, platoon.accel_max_mps2), np.full(n, platoon.speed_max_mps)]
    for i in range(m):
        for k in range(1, t + 1):
            r = 2 * n + i * t + k - 1
            rows.append(r); cols.append(idx(iq, i, k)); vals.append(-1.0)  # noqa: E702
            if i > 0:
                rows.append(r); cols.append(idx(iq, i - 1, k)); vals.append(1.0)  # noqa: E702
    g = sp.csc_matrix((vals, (rows, cols)), shape=(3 * n, 4 * n))
    lo.append(np.full(n, platoon.length_m + min_gap_m))
    hi.append(np.full(n, np.inf))
    return aeq, beq, c, d, g, np.concatenate(lo), np.concatenate(hi)


def solve_preview(
    platoon: PlatoonConfig, cfg: OraclePreviewConfig, leader_position_m: np.ndarray, leader_speed_mps: np.ndarray,
    position_m: np.ndarray, speed_mps: np.ndarray, accel_mps2: np.ndarray, where: str = "",
    tau_s: np.ndarray | None = None,
) -> PreviewSolution:
    """The perfect-preview optimum of one episode (see the module docstring); DctError if it cannot be found.
    tau_s: (M,) each follower's driveline lag in this episode (None: platoon.tau_s for all)."""
    aeq, beq, c, d, g, lo, hi = _qp(
        platoon, leader_position_m, leader_speed_mps, position_m, speed_mps, accel_mps2, cfg.min_gap_m, tau_s
    )
    m, t = len(position_m), len(leader_speed_mps) - 1
    hess = (2.0 * (c.T @ c)).tocsc()
    lin = -2.0 * (c.T @ d)
    z, iterations = _active_set(hess, lin, aeq, beq, g, lo, hi)
    method = "kkt"
    if z is None:
        z, iterations = _osqp(hess, lin, aeq, beq, g, lo, hi, cfg, where)
        method = "osqp"
    r = c @ z - d
    u = z[: m * t].reshape(m, t).T
    return PreviewSolution(np.clip(u, platoon.accel_min_mps2, platoon.accel_max_mps2), float(r @ r) / (m * t),
                           method, iterations)  # fmt: skip


def _active_set(hess, lin, aeq, beq, g, lo, hi, max_rounds: int = 20):
    """The QP's exact optimum by a primal-dual active-set loop on sparse KKT systems, or (None, rounds).

    Each round solves the equality-constrained problem with the current active bounds held as
    equalities; bounds the solution violates join, active bounds whose multiplier has the wrong sign
    leave. It stops when the solution is feasible and every active multiplier has the right sign: the
    KKT conditions of the convex QP hold, so the point is its optimum. Bounds bind rarely here (a hard
    start, a hard brake), so this takes a few rounds; when it does not settle, OSQP takes over.
    """
    nz, neq = aeq.shape[1], aeq.shape[0]
    upper = np.zeros(g.shape[0], dtype=bool)  # active at hi
    lower = np.zeros(g.shape[0], dtype=bool)  # active at lo
    reg = 1e-12 * sp.eye(nz)  # the states enter the cost only through the residuals: keep the block regular
    for rounds in range(1, max_rounds + 1):
        act = np.flatnonzero(upper | lower)
        b_act = g[act]
        kkt = sp.bmat([[hess + reg, aeq.T, b_act.T], [aeq, None, None], [b_act, None, None]], format="csc")
        rhs = np.concatenate([-lin, beq, np.where(upper[act], hi[act], lo[act])])
        with warnings.catch_warnings():
            # a singular system (contradictory active bounds) gives NaNs: the loop hands over to OSQP
            warnings.simplefilter("ignore", scipy.sparse.linalg.MatrixRankWarning)
            sol = scipy.sparse.linalg.spsolve(kkt, rhs)
        if not np.all(np.isfinite(sol)):
            return None, rounds
        z, mu = sol[:nz], sol[nz + neq :]
        bounded = g @ z
        over, under = bounded > hi + _BOUND_SLACK, bounded < lo - _BOUND_SLACK
        # stationarity H z + lin + Aeq' y + B' mu = 0: an active upper bound needs mu >= 0, a lower one mu <= 0
        wrong = np.zeros_like(upper)
        wrong[act] = np.where(upper[act], mu < -_BOUND_SLACK, mu > _BOUND_SLACK)
        if not over.any() and not under.any() and not wrong.any():
            return z, rounds
        upper = (upper & ~wrong) | over
        lower = (lower & ~wrong) | under
    return None, max_rounds


def _osqp(hess, lin, aeq, beq, g, lo, hi, cfg: OraclePreviewConfig, where: str):
    try:
        import osqp
    except ImportError:
        raise RecipeError("oracle-preview needs the QP solver OSQP: pip install osqp") from None
    a = sp.vstack([aeq, g], format="csc")
    low, high = np.concatenate([beq, lo]), np.concatenate([beq, hi])
    prob = osqp.OSQP()
    prob.setup(sp.triu(hess, format="csc"), lin, a, low, high, verbose=False, eps_abs=cfg.tolerance,
               eps_rel=cfg.tolerance, max_iter=cfg.max_iter, polishing=True)  # fmt: skip
    res = prob.solve(raise_error=False)
    status = str(res.info.status)
    if status != "solved":
        raise DctError(f"oracle-preview: the QP of {where or 'an episode'} was not solved (OSQP: {status}); "
                       "no bound is reported for it")  # fmt: skip
    return np.asarray(res.x), int(res.info.iter)


class PreviewOptimum:
    """Plays each episode's perfect-preview optimum open loop (see the module docstring).

    It needs the leader's whole window before the episode starts: the episode driver hands it over
    through `preview(leader_speed_mps, leader_accel_mps2)` right after every reset (dct.loops.evaluate.drive_batch),
    and each follower's lag of the episode through `lags(tau_s)` (without it the plan takes platoon.tau_s).
    The plan is solved at the episode's first observation, from the followers' initial state.
    """

    wants_preview = True
    wants_lags = True
    plays_unfiltered = True  # the episode driver turns the safety filter off for it (module docstring)

    def __init__(self, cfg: OraclePreviewConfig, platoon: PlatoonConfig):
        self.cfg, self.platoon = cfg, platoon
        self._leader_speed: np.ndarray | None = None
        self._plan: np.ndarray | None = None  # (E, T, M)
        self._tau_s: np.ndarray | None = None  # (E, M) each follower's lag this episode; None: platoon.tau_s
        self.solutions: list[PreviewSolution] = []
        self.episodes: list[tuple[str, int]] = []

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        if env_mask is not None:
            raise DctError("oracle-preview plans whole episodes: it cannot restart single envs (training)")
        self._leader_speed, self._plan, self._tau_s = None, None, None

    def lags(self, tau_s: np.ndarray) -> None:
        """Each follower's driveline lag (E, M) in the episodes about to run (privileged, like the preview)."""
        self._tau_s = np.asarray(tau_s, dtype=np.float64)

    def preview(
        self, leader_speed_mps: np.ndarray, leader_accel_mps2: np.ndarray, episodes: list[tuple[str, int]] | None = None
    ) -> None:
        """The leader's speeds (E, T+1) of the episodes about to run, from their first state on, and each
        episode's (profile name, seed) for messages and metrics.json."""
        self._leader_speed = np.asarray(leader_speed_mps, dtype=np.float64)
        self.episodes = list(episodes or [])

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        if self._leader_speed is None:
            raise DctError("oracle-preview needs the leader's future: run it through dct eval or dct oracle")
        if self._plan is None:
            self._plan = self._solve(obs)
        steps = np.minimum(obs.step.astype(np.int64), self._plan.shape[1] - 1)
        u = self._plan[np.arange(obs.n_envs), steps]
        none = np.zeros((obs.n_envs, obs.n_vehicles - 1), dtype=bool)
        return u, received_adjacency(obs.n_envs, obs.n_vehicles, {-1: none})

    def _solve(self, obs: Observation) -> np.ndarray:
        if np.any(obs.step != 0):
            raise DctError("oracle-preview must see each episode from its first step")
        dt = self.platoon.dt_s
        plans = []
        for e in range(obs.n_envs):
            speed0 = self._leader_speed[e]
            leader_pos = obs.position_m[e, 0] + dt * np.concatenate([[0.0], np.cumsum(speed0[1:])])
            profile, seed = self.episodes[e] if e < len(self.episodes) else (f"env {e}", 0)
            tau = None if self._tau_s is None else self._tau_s[e]
            sol = solve_preview(self.platoon, self.cfg, leader_pos, speed0, obs.position_m[e, 1:],
                                obs.speed_mps[e, 1:], obs.accel_mps2[e, 1:], f"{profile} (seed {seed})", tau)  # fmt: skip
            sol = replace(sol, profile=profile, seed=seed)
            self.solutions.append(sol)
            plans.append(sol.command_mps2)
        return np.stack(plans)
