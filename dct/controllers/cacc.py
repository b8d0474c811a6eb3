"""PATH CACC (Rajamani) and Ploeg CACC on received V2V data, zero-order hold on loss, ACC fallback when stale.

Both sense the gap and relative speed by radar, as every deployed CACC does (its ACC fallback needs the
radar anyway); V2V supplies the predecessor's (and for PATH the leader's) acceleration and speed.
"""

from __future__ import annotations

import math

import numpy as np

from dct.controllers.acc import acc_law
from dct.controllers.adjacency import leader_adjacency, received_adjacency
from dct.platoon.dynamics import desired_gap_m
from dct.platoon.observe import A, Observation, V
from dct.recipe import PathCaccConfig, PlatoonConfig, PloegCaccConfig


def _fresh(avail: np.ndarray, age_ms: np.ndarray, max_age_ms: float) -> np.ndarray:
    return avail & (np.nan_to_num(age_ms, nan=np.inf) <= max_age_ms)


class PathCacc:
    """u = (1-C1) a_{i-1} + C1 a_0 - (2ξ - C1(ξ+√(ξ²-1))) ω ε̇ - (ξ+√(ξ²-1)) ω C1 (v_i - v_0) - ω² ε.

    ε = desired gap - gap (CTHP), ε̇ = v_i - v_{i-1} + h a_i. The held (zero-order hold) predecessor and
    leader samples are used while younger than max_age_ms; otherwise the follower drives ACC.
    """

    def __init__(self, cfg: PathCaccConfig, platoon: PlatoonConfig):
        self.cfg, self.platoon = cfg, platoon
        root = math.sqrt(max(cfg.xi**2 - 1.0, 0.0))
        self.k_eps_dot = (2 * cfg.xi - cfg.c1 * (cfg.xi + root)) * cfg.omega_n
        self.k_leader_speed = (cfg.xi + root) * cfg.omega_n * cfg.c1
        self.k_eps = cfg.omega_n**2

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        pass

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        cfg, h = self.cfg, self.platoon.headway_s
        speed, accel = obs.speed_mps[:, 1:], obs.accel_mps2[:, 1:]
        pred, pred_age, pred_avail = obs.from_sender(-1)
        lead, lead_age, lead_avail = obs.from_leader()
        pred_ok = _fresh(pred_avail, pred_age, cfg.max_age_ms)
        lead_ok = _fresh(lead_avail, lead_age, cfg.max_age_ms)
        ok = pred_ok & lead_ok
        eps = desired_gap_m(speed, self.platoon) - obs.radar_gap_m[:, 1:]
        eps_dot = -obs.radar_rel_speed_mps[:, 1:] + h * accel
        u = (
            (1 - cfg.c1) * np.nan_to_num(pred[..., A])
            + cfg.c1 * np.nan_to_num(lead[..., A])
            - self.k_eps_dot * eps_dot
            - self.k_leader_speed * (speed - np.nan_to_num(lead[..., V]))
            - self.k_eps * eps
        )
        u = np.where(ok, u, acc_law(obs, cfg.fallback, self.platoon))
        adj = received_adjacency(obs.n_envs, obs.n_vehicles, {-1: ok})
        return u, leader_adjacency(adj, ok)


class PloegCacc:
    """Ploeg et al. 2011: h u̇ = -u + k_p e + k_d ė + a_{i-1}, discretised with the step dt.

    e = gap - (d0 + h v_i), ė = v_{i-1} - v_i - h a_i; a_{i-1} is the held V2V sample (the predecessor
    broadcasts its acceleration). Without a fresh sample the feed-forward drops out and the law is ACC.
    """

    def __init__(self, cfg: PloegCaccConfig, platoon: PlatoonConfig):
        self.cfg, self.platoon = cfg, platoon

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        pass

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        cfg, p = self.cfg, self.platoon
        speed, accel = obs.speed_mps[:, 1:], obs.accel_mps2[:, 1:]
        pred, pred_age, pred_avail = obs.from_sender(-1)
        ok = _fresh(pred_avail, pred_age, cfg.max_age_ms)
        e = obs.radar_gap_m[:, 1:] - desired_gap_m(speed, p)
        e_dot = obs.radar_rel_speed_mps[:, 1:] - p.headway_s * accel
        u_prev = obs.last_command_mps2[:, 1:]
        target = cfg.kp * e + cfg.kd * e_dot + np.nan_to_num(pred[..., A])
        h = max(p.headway_s, p.dt_s)
        u = u_prev + (p.dt_s / h) * (target - u_prev)
        u = np.where(ok, u, acc_law(obs, cfg.fallback, p))
        return u, received_adjacency(obs.n_envs, obs.n_vehicles, {-1: ok})
