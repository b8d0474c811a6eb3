"""DMPC-CACC: every follower solves a short-horizon QP on its predecessor's broadcast plan (OSQP).

At each step follower i predicts its own motion over H steps with the CAV model of eq. 1 (lag tau,
the simulator's Euler step) and its predecessor's from the newest V2V packet: the sample
{p, v, acc, t} and the command plan the predecessor solved for when it took that sample. Both ride in
the same packet, so loss and delay apply to the plan as to the sample: a plan H_age steps old is
shifted by its age. The leader plans nothing (its future is extrapolated with a decaying acceleration,
a' = rho a), nor does a predecessor whose plan is lost or too old. Follower i then minimises

    sum_{k=1..H} q_s (gap_k - d0 - h v_k)^2 + q_v (v_pred,k - v_k)^2 + r u_{k-1}^2 + r_d (u_{k-1} - u_{k-2})^2

subject to u in [accel_min, accel_max], gap_k >= min_gap_m and v_k >= 0, with gap_k the radar gap now
plus the predicted displacements. The first command is applied (receding horizon) and the whole plan
is broadcast with the next sample.

Cost per step: the QP has H variables and a constant Hessian. Its unconstrained minimiser is one
batched matrix product for every follower of every env; where it meets every bound it is the QP's
optimum. Only the rest go to OSQP (a few percent of the steps on the bundled profiles), one small solve
each with warm-started workspaces. A QP OSQP cannot solve hands that follower to the ACC fallback for the
step, and `qp_fallbacks` counts it.

Without a fresh sample (the switch rule of dct/controllers/cacc.py, `degraded_mask`) a follower drives
its degraded mode: `acc`, the ACC fallback law; or `kalman` (Ploeg et al., IEEE T-ITS 16(1), 2015), the
same QP with the predecessor's state now taken from the radar (speed = own speed + relative speed) and
the radar Kalman estimate of its acceleration (dct/controllers/kalman.py), extrapolated with the
decaying acceleration as a predecessor without a plan is. Its plan is broadcast as any other.

References
----------
W. B. Dunbar and D. S. Caveney, "Distributed receding horizon control of vehicle platoons: stability and
string stability", IEEE Transactions on Automatic Control 57(3), 620-633, 2012.
B. Stellato, G. Banjac, P. Goulart, A. Bemporad and S. Boyd, "OSQP: an operator splitting solver for
quadratic programs", Mathematical Programming Computation 12(4), 637-672, 2020.
"""

from __future__ import annotations

import numpy as np

from dct.controllers.acc import acc_law
from dct.controllers.adjacency import received_adjacency
from dct.controllers.cacc import Degradable, degraded_mask
from dct.core.errors import RecipeError
from dct.core.recipe import PlatoonConfig
from dct.methods import DmpcCaccConfig
from dct.platoon.observe import A, Observation, P, V, fresh

_BOUND_SLACK = 1e-9


def prediction_matrices(dt_s: float, tau_s: float, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Own motion over the horizon as affine maps of x0 = [v, a] and the commands U (H,).

    Returns (phi_dp (H, 2), gamma_dp (H, H), phi_v (H, 2), gamma_v (H, H)): displacement p_k - p_0 and
    speed v_k for k = 1..H, each phi @ x0 + gamma @ U, for v' = v + dt a, p' = p + dt v',
    a' = (1 - dt/tau) a + dt/tau u.
    """
    lag = dt_s / tau_s
    f = np.array([[1.0, dt_s, dt_s * dt_s], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0 - lag]])  # [dp, v, a]
    g = np.array([0.0, 0.0, lag])
    phi = np.zeros((horizon, 3, 3))
    gamma = np.zeros((horizon, 3, horizon))
    x_phi, x_gamma = np.eye(3), np.zeros((3, horizon))
    for k in range(horizon):
        x_phi = f @ x_phi
        x_gamma = f @ x_gamma
        x_gamma[:, k] += g
        phi[k], gamma[k] = x_phi, x_gamma
    # x0 = [0, v, a]: drop the displacement column
    return phi[:, 0, 1:], gamma[:, 0, :], phi[:, 1, 1:], gamma[:, 1, :]


def roll_forward(
    position_m: np.ndarray, speed_mps: np.ndarray, accel_mps2: np.ndarray, commands: np.ndarray,
    has_plan: np.ndarray, steps: int, dt_s: float, tau_s: float, accel_decay: float,
) -> tuple[np.ndarray, np.ndarray]:
    """A vehicle's predicted (position, speed), each (..., steps + 1) from its state now.

    commands (..., C) are the planned commands from now on, held at the last one past the plan; where
    has_plan is False the acceleration decays instead, a' = accel_decay a.
    """
    lag = dt_s / tau_s
    p, v, a = position_m.astype(np.float64), speed_mps.astype(np.float64), accel_mps2.astype(np.float64)
    ps, vs = [p], [v]
    last = commands.shape[-1] - 1
    for k in range(steps):
        u = commands[..., min(k, last)]
        v = np.maximum(v + dt_s * a, 0.0)
        p = p + dt_s * v
        a = np.where(has_plan, (1.0 - lag) * a + lag * u, accel_decay * a)
        ps.append(p)
        vs.append(v)
    return np.stack(ps, axis=-1), np.stack(vs, axis=-1)


class DmpcCacc(Degradable):
    """dmpc-cacc (see the module docstring): receding-horizon QPs on broadcast plans, degraded when stale."""

    def __init__(self, cfg: DmpcCaccConfig, platoon: PlatoonConfig):
        try:
            import osqp  # noqa: F401 - the solver must be there before the first episode
        except ImportError:
            raise RecipeError("dmpc-cacc needs the QP solver OSQP: pip install osqp") from None
        super().__init__(cfg, platoon)
        h, dt, hw = cfg.horizon_steps, platoon.dt_s, platoon.headway_s
        self.phi_dp, self.gamma_dp, self.phi_v, self.gamma_v = prediction_matrices(dt, platoon.tau_s, h)
        m_e = self.gamma_dp + hw * self.gamma_v  # e_k = c_e - m_e U
        diff = np.eye(h) - np.eye(h, k=-1)  # (u_k - u_{k-1}), u_{-1} = the last command
        self.m_e, self.diff = m_e, diff
        hess = 2.0 * (cfg.q_spacing * m_e.T @ m_e + cfg.q_speed * self.gamma_v.T @ self.gamma_v
                      + cfg.r_input * np.eye(h) + cfg.r_delta * diff.T @ diff)  # fmt: skip
        self.hess = hess
        self.solve_free = -np.linalg.inv(hess)  # U* = solve_free @ q where no bound binds
        self.max_lag_steps = int(np.floor(cfg.max_age_ms / (1000.0 * dt) + 1e-9))
        self.ring = self.max_lag_steps + 2
        self.qp_fallbacks = 0
        self.qp_solves = 0
        self._prob = None
        self._plans = np.zeros((0,))
        self._plan_step = np.zeros((0,), dtype=np.int64)

    # ------------------------------------------------------------------ episode memory
    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        super().reset(n_envs, n_vehicles, env_mask)
        if env_mask is None or self._plans.shape[:2] != (self.ring, n_envs):
            self._plans = np.zeros((self.ring, n_envs, n_vehicles, self.cfg.horizon_steps))
            self._plan_step = np.full((self.ring, n_envs, n_vehicles), -1, dtype=np.int64)
        else:
            self._plan_step[:, np.asarray(env_mask, dtype=bool)] = -1

    # ------------------------------------------------------------------ the step
    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        cfg, p = self.cfg, self.platoon
        e_n, n = obs.n_envs, obs.n_vehicles
        if self._plans.shape[:3] != (self.ring, e_n, n):
            self.reset(e_n, n)
        pred, pred_age, pred_avail = obs.from_sender(-1)
        ok = ~degraded_mask(fresh(pred_avail, pred_age, cfg.max_age_ms))
        a_hat = self._accel_estimate(obs)
        # who solves the QP: the followers with a fresh sample, and in kalman mode every follower
        plans = ok if a_hat is None else np.ones_like(ok)
        age_steps = np.where(ok, np.round(np.nan_to_num(pred_age) / (1000.0 * p.dt_s)), 0).astype(np.int64)
        step = obs.step.astype(np.int64)[:, None]  # (E, 1)

        # the predecessor's plan made when it took the sample we hold (the decision before that sample)
        made = step - age_steps - 1
        senders = np.broadcast_to(np.arange(n - 1), made.shape)  # follower r's predecessor is r - 1 (0: leader)
        slot = np.mod(made, self.ring)
        envs = np.broadcast_to(np.arange(e_n)[:, None], made.shape)
        has_plan = ok & (senders > 0) & (made >= 0) & (self._plan_step[slot, envs, senders] == made)
        plan = self._plans[slot, envs, senders]  # (E, M, H): u_{s-1}, u_s, ...; the sample already holds u_{s-1}
        future = np.concatenate([plan[..., 1:], plan[..., -1:]], axis=-1)
        horizon = cfg.horizon_steps
        span = int(age_steps.max()) + horizon if age_steps.size else horizon
        pred_p, pred_v, pred_a = np.nan_to_num(pred[..., P]), np.nan_to_num(pred[..., V]), np.nan_to_num(pred[..., A])
        if a_hat is not None:  # degraded: the predecessor now, from radar (only displacements from now count)
            pred_p = np.where(ok, pred_p, 0.0)
            pred_v = np.where(ok, pred_v, obs.speed_mps[:, 1:] + np.nan_to_num(obs.radar_rel_speed_mps[:, 1:]))
            pred_a = np.where(ok, pred_a, a_hat)
        pp, pv = roll_forward(pred_p, pred_v, pred_a, future, has_plan, span, p.dt_s, p.tau_s, cfg.pred_accel_decay)
        # from the sample's instant to now (its age), then H more steps
        k = age_steps[..., None] + np.arange(horizon + 1)
        pp, pv = np.take_along_axis(pp, k, axis=-1), np.take_along_axis(pv, k, axis=-1)
        d_pred = pp[..., 1:] - pp[..., :1]  # (E, M, H) predicted displacement from now
        v_pred = pv[..., 1:]

        x0 = np.stack([obs.speed_mps[:, 1:], obs.accel_mps2[:, 1:]], axis=-1)  # (E, M, 2)
        gap0 = np.nan_to_num(obs.radar_gap_m[:, 1:])
        free_dp, free_v = x0 @ self.phi_dp.T, x0 @ self.phi_v.T  # (E, M, H)
        c_e = gap0[..., None] + d_pred - free_dp - p.standstill_m - p.headway_s * free_v
        c_v = v_pred - free_v
        u_prev = obs.last_command_mps2[:, 1:]
        delta0 = np.zeros_like(c_v)
        delta0[..., 0] = u_prev
        lin = -2.0 * (cfg.q_spacing * c_e @ self.m_e + cfg.q_speed * c_v @ self.gamma_v + cfg.r_delta * delta0 @ self.diff)
        plan_new = lin @ self.solve_free.T  # (E, M, H)

        gap_room = gap0[..., None] + d_pred - free_dp - cfg.min_gap_m  # gamma_dp U <= room
        speed_floor = -free_v  # gamma_v U >= -free_v
        bad = (
            (plan_new.max(axis=-1) > p.accel_max_mps2 + _BOUND_SLACK)
            | (plan_new.min(axis=-1) < p.accel_min_mps2 - _BOUND_SLACK)
            | np.any(plan_new @ self.gamma_dp.T > gap_room + _BOUND_SLACK, axis=-1)
            | np.any(plan_new @ self.gamma_v.T < speed_floor - _BOUND_SLACK, axis=-1)
        ) & plans
        failed = np.zeros_like(ok)
        for e, i in zip(*np.nonzero(bad), strict=True):
            u, solved = self._solve_qp(lin[e, i], gap_room[e, i], speed_floor[e, i])
            plan_new[e, i] = u
            failed[e, i] = not solved
        self.qp_fallbacks += int(failed.sum())

        use = plans & ~failed
        command = np.where(use, plan_new[..., 0], acc_law(obs, cfg.fallback, p))
        # broadcast: the plan rides with the sample the next step produces; a follower on ACC has none
        s = np.mod(obs.step.astype(np.int64), self.ring)
        rows = np.arange(e_n)
        self._plans[s, rows, 1:] = plan_new
        self._plan_step[s, rows, 1:] = np.where(use, obs.step.astype(np.int64)[:, None], -1)
        return command, received_adjacency(e_n, n, {-1: ok & ~failed})

    def _solve_qp(self, lin: np.ndarray, gap_room: np.ndarray, speed_floor: np.ndarray) -> tuple[np.ndarray, bool]:
        """One follower's QP with its bounds (OSQP, one workspace reused: the Hessian never changes)."""
        import osqp
        import scipy.sparse as sp

        p, h = self.platoon, self.cfg.horizon_steps
        low = np.concatenate([np.full(h, p.accel_min_mps2), np.full(h, -np.inf), speed_floor])
        high = np.concatenate([np.full(h, p.accel_max_mps2), gap_room, np.full(h, np.inf)])
        if self._prob is None:
            a = sp.csc_matrix(np.vstack([np.eye(h), self.gamma_dp, self.gamma_v]))
            self._prob = osqp.OSQP()
            self._prob.setup(sp.triu(sp.csc_matrix(self.hess), format="csc"), lin, a, low, high, verbose=False,
                             eps_abs=1e-6, eps_rel=1e-6, polishing=True, max_iter=4000)  # fmt: skip
        else:
            self._prob.update(q=lin, l=low, u=high)
        res = self._prob.solve(raise_error=False)
        self.qp_solves += 1
        if str(res.info.status) not in ("solved", "solved inaccurate") or res.x is None:
            return np.zeros(h), False
        return np.clip(np.asarray(res.x), p.accel_min_mps2, p.accel_max_mps2), True
