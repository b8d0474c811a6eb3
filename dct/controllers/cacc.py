"""PATH CACC (Rajamani) and Ploeg CACC on received V2V data, zero-order hold on loss, a degraded mode when stale.

Both sense the gap and relative speed by radar, as every deployed CACC does (its ACC fallback needs the
radar anyway); V2V supplies the predecessor's (and for PATH the leader's) acceleration and speed.

The switch rule (`degraded_mask`): a follower drives its CACC law while every sample that law needs is
held and no older than `max_age_ms` (age == max_age_ms is still fresh); otherwise it drives its degraded
mode, and back on the first step a fresh sample is held again. The degraded mode is the recipe's
`degraded`: `acc` = the ACC law with the `fallback` gains; `kalman` = graceful degradation (Ploeg et al.,
IEEE T-ITS 16(1), 2015): the same law on radar, its V2V predecessor acceleration replaced by the radar
Kalman estimate (dct/controllers/kalman.py), the leader's terms of PATH dropped (c1 = 0), since they need
the leader's V2V data (a fresh predecessor sample is still used when only the leader's is stale). The filter runs every step in `kalman` mode, so its estimate has converged when the radio goes quiet.
"""

from __future__ import annotations

import math

import numpy as np

from dct.controllers.acc import acc_law
from dct.controllers.adjacency import leader_adjacency, received_adjacency
from dct.controllers.dcacc import ploeg_law
from dct.controllers.kalman import PredecessorAccelEstimator
from dct.core.recipe import PathCaccConfig, PlatoonConfig
from dct.platoon.dynamics import desired_gap_m
from dct.platoon.observe import A, Observation, V, fresh


def degraded_mask(*fresh_masks: np.ndarray) -> np.ndarray:
    """The followers that drive their degraded mode: some sample their CACC law needs is not fresh."""
    return ~np.logical_and.reduce(fresh_masks)


class Degradable:
    """The degraded-mode state shared by the CACCs: a radar Kalman filter when `degraded: kalman`."""

    def __init__(self, cfg, platoon: PlatoonConfig):
        self.cfg, self.platoon = cfg, platoon
        self.estimator = PredecessorAccelEstimator(cfg.kalman, platoon.dt_s) if cfg.degraded == "kalman" else None

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        if self.estimator is not None:
            self.estimator.reset(n_envs, n_vehicles, env_mask)

    def _accel_estimate(self, obs: Observation) -> np.ndarray | None:
        return None if self.estimator is None else self.estimator.estimate(obs)

    def _feed_forward(self, obs: Observation, held_accel_mps2: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """The a_{i-1} a law with one feed-forward runs on: the held V2V sample where `ok`; in kalman mode the
        estimate elsewhere. The filter runs here every step, so it has converged when the radio goes quiet."""
        a_hat = self._accel_estimate(obs)
        return held_accel_mps2 if a_hat is None else np.where(ok, held_accel_mps2, a_hat)

    def _degrade(self, obs: Observation, u: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """The commands u of that law, with the ACC fallback where not `ok` in acc mode (in kalman mode u
        already runs on the estimate there)."""
        return u if self.estimator is not None else np.where(ok, u, acc_law(obs, self.cfg.fallback, self.platoon))


class PathCacc(Degradable):
    """u = (1-C1) a_{i-1} + C1 a_0 - (2ξ - C1(ξ+√(ξ²-1))) ω ε̇ - (ξ+√(ξ²-1)) ω C1 (v_i - v_0) - ω² ε.

    ε = desired gap - gap (CTHP), ε̇ = v_i - v_{i-1} + h a_i. The held (zero-order hold) predecessor and
    leader samples are used while no older than max_age_ms; otherwise the degraded mode: ACC, or the law
    with C1 = 0 and the Kalman estimate of a_{i-1}: u = â_{i-1} - 2ξω ε̇ - ω² ε.
    """

    def __init__(self, cfg: PathCaccConfig, platoon: PlatoonConfig):
        super().__init__(cfg, platoon)
        root = math.sqrt(max(cfg.xi**2 - 1.0, 0.0))
        self.k_eps_dot = (2 * cfg.xi - cfg.c1 * (cfg.xi + root)) * cfg.omega_n
        self.k_leader_speed = (cfg.xi + root) * cfg.omega_n * cfg.c1
        self.k_eps = cfg.omega_n**2
        self.k_eps_dot_alone = 2 * cfg.xi * cfg.omega_n  # k_eps_dot at C1 = 0

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        cfg, h = self.cfg, self.platoon.headway_s
        speed, accel = obs.speed_mps[:, 1:], obs.accel_mps2[:, 1:]
        pred, pred_age, pred_avail = obs.from_sender(-1)
        lead, lead_age, lead_avail = obs.from_leader()
        pred_ok = fresh(pred_avail, pred_age, cfg.max_age_ms)
        lead_ok = fresh(lead_avail, lead_age, cfg.max_age_ms)
        degraded = degraded_mask(pred_ok, lead_ok)
        ok = ~degraded
        eps = desired_gap_m(speed, self.platoon) - obs.radar_gap_m[:, 1:]
        eps_dot = -obs.radar_rel_speed_mps[:, 1:] + h * accel
        u = (
            (1 - cfg.c1) * np.nan_to_num(pred[..., A])
            + cfg.c1 * np.nan_to_num(lead[..., A])
            - self.k_eps_dot * eps_dot
            - self.k_leader_speed * (speed - np.nan_to_num(lead[..., V]))
            - self.k_eps * eps
        )
        a_hat = self._accel_estimate(obs)
        if a_hat is None:
            fallback, pred_used = acc_law(obs, cfg.fallback, self.platoon), ok
        else:  # a fresh predecessor sample still beats the estimate when only the leader's is stale
            a_pred = np.where(pred_ok, np.nan_to_num(pred[..., A]), a_hat)
            fallback, pred_used = a_pred - self.k_eps_dot_alone * eps_dot - self.k_eps * eps, pred_ok
        u = np.where(ok, u, fallback)
        adj = received_adjacency(obs.n_envs, obs.n_vehicles, {-1: pred_used})
        return u, leader_adjacency(adj, ok)


class PloegCacc(Degradable):
    """Ploeg et al. 2011: h u̇ = -u + k_p e + k_d ė + a_{i-1}, discretised with the step dt.

    e = gap - (d0 + h v_i), ė = v_{i-1} - v_i - h a_i; a_{i-1} is the held V2V sample (the predecessor
    broadcasts its acceleration). Without a fresh sample the degraded mode: ACC, or (kalman) the same law
    with the Kalman estimate â_{i-1}, which is dCACC (dct/controllers/dcacc.py).
    """

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        cfg, p = self.cfg, self.platoon
        pred, pred_age, pred_avail = obs.from_sender(-1)
        ok = ~degraded_mask(fresh(pred_avail, pred_age, cfg.max_age_ms))
        u = ploeg_law(obs, cfg.kp, cfg.kd, self._feed_forward(obs, np.nan_to_num(pred[..., A]), ok), p)
        return self._degrade(obs, u, ok), received_adjacency(obs.n_envs, obs.n_vehicles, {-1: ok})
