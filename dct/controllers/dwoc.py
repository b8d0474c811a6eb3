"""DWOC: multi-predecessor linear feedback whose weights follow link quality (age, recent loss).

Each received predecessor state is extrapolated over its age (constant acceleration). Follower i forms,
for each predecessor j = i-1 .. i-K, the multi-hop errors of eq. 4 (desired distance approximated with
its own speed for the vehicles in between, which it cannot observe) and combines them with weights
w_j ∝ hop_decay^(hop-1) · exp(-age_j / age_scale) · (1 - recent loss of link j->i).

With no usable link (every weight 0) the follower drives its degraded mode: `acc`, the ACC fallback
law; or `kalman` (Ploeg et al., IEEE T-ITS 16(1), 2015), the one-hop law on radar with the radar Kalman
estimate of the predecessor's acceleration, u = k_p e + k_v Δv + k_a â_{i-1} (dct/controllers/kalman.py).
"""

from __future__ import annotations

import numpy as np

from dct.controllers.acc import acc_law
from dct.controllers.adjacency import received_adjacency
from dct.controllers.kalman import PredecessorAccelEstimator
from dct.core.recipe import DwocConfig, PlatoonConfig
from dct.platoon.dynamics import desired_gap_m, multi_hop_spacing_error_m
from dct.platoon.observe import A, Observation, P, T, V, extrapolate


class Dwoc:
    def __init__(self, cfg: DwocConfig, platoon: PlatoonConfig):
        self.cfg, self.platoon = cfg, platoon
        self.loss_rate: np.ndarray | None = None  # (E, K, N-1) running estimate per link
        self.last_t: np.ndarray | None = None  # (E, K, N-1) sample time last seen
        self.estimator = PredecessorAccelEstimator(cfg.kalman, platoon.dt_s) if cfg.degraded == "kalman" else None

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        shape = (n_envs, self.cfg.predecessors, n_vehicles - 1)
        if self.loss_rate is None or self.loss_rate.shape != shape or env_mask is None:
            self.loss_rate = np.zeros(shape)
            self.last_t = np.full(shape, np.nan)
        else:
            self.loss_rate[env_mask] = 0.0
            self.last_t[env_mask] = np.nan
        if self.estimator is not None:
            self.estimator.reset(n_envs, n_vehicles, env_mask)

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        cfg, p = self.cfg, self.platoon
        if self.loss_rate is None:
            self.reset(obs.n_envs, obs.n_vehicles)
        speed = obs.speed_mps[:, 1:]
        own_p = obs.position_m[:, 1:]
        alpha = 1.0 / cfg.loss_window_steps
        weights, feedback, used = [], [], {}
        for k in range(cfg.predecessors):
            hop = k + 1
            sample, age_ms, avail = obs.from_sender(-hop)
            # a new arrival shows as a newer sample time; no arrival this step counts as a loss
            arrived = avail & (sample[..., T] != self.last_t[:, k])
            self.loss_rate[:, k] = (1 - alpha) * self.loss_rate[:, k] + alpha * (~arrived)
            self.last_t[:, k] = np.where(avail, sample[..., T], self.last_t[:, k])
            usable = avail & (np.nan_to_num(age_ms, nan=np.inf) <= cfg.max_age_ms)
            now = extrapolate(sample, np.nan_to_num(age_ms) / 1000.0)
            e_p = multi_hop_spacing_error_m(now[..., P], own_p, hop, speed, p) / hop  # per hop
            e_v = now[..., V] - speed
            law = cfg.kp * e_p + cfg.kv * e_v + cfg.ka * now[..., A]
            w = cfg.hop_decay ** (hop - 1) * np.exp(-np.nan_to_num(age_ms) / cfg.age_scale_ms)
            w = np.where(usable, w * (1.0 - self.loss_rate[:, k]), 0.0)
            weights.append(w)
            feedback.append(np.where(usable, law, 0.0))
            used[-hop] = usable & (w > 0)
        w_all = np.stack(weights)
        total = w_all.sum(axis=0)
        u = np.where(
            total > 0,
            (w_all * np.stack(feedback)).sum(axis=0) / np.where(total > 0, total, 1.0),
            self._degraded(obs),
        )
        return u, received_adjacency(obs.n_envs, obs.n_vehicles, used)

    def _degraded(self, obs: Observation) -> np.ndarray:
        """The command of a follower without a usable link, (E, N-1)."""
        cfg, p = self.cfg, self.platoon
        if self.estimator is None:
            return acc_law(obs, cfg.fallback, p)
        e_p = obs.radar_gap_m[:, 1:] - desired_gap_m(obs.speed_mps[:, 1:], p)
        return cfg.kp * e_p + cfg.kv * obs.radar_rel_speed_mps[:, 1:] + cfg.ka * self.estimator.estimate(obs)
