"""dCACC: Ploeg's degraded CACC, the Ploeg CACC law with a radar Kalman estimate as its feed-forward.

J. Ploeg, E. Semsar-Kazerooni, G. Lijster, N. van de Wouw, J. van Nunen, "Graceful Degradation of
Cooperative Adaptive Cruise Control", IEEE Transactions on Intelligent Transportation Systems 16(1),
pp. 488-497, 2015. The law is that of J. Ploeg, B. Scheepers, E. van Nunen, N. van de Wouw, H. Nijmeijer,
"Design and experimental evaluation of cooperative adaptive cruise control", IEEE ITSC 2011:

    h u̇ = -u + k_p e + k_d ė + â_{i-1},   e = gap - (d0 + h v_i),   ė = Δv - h a_i

with â_{i-1} the Kalman filter's estimate (dct/controllers/kalman.py) in place of the V2V sample. It needs
no V2V at all (its adjacency is empty); it is also the degraded mode of Ploeg CACC.
"""

from __future__ import annotations

import numpy as np

from dct.controllers.kalman import PredecessorAccelEstimator
from dct.core.recipe import DcaccConfig, PlatoonConfig
from dct.platoon.dynamics import desired_gap_m
from dct.platoon.observe import Observation


def ploeg_law(obs: Observation, kp: float, kd: float, feed_forward_mps2: np.ndarray, platoon: PlatoonConfig) -> np.ndarray:
    """One step of h u̇ = -u + k_p e + k_d ė + a_ff (explicit Euler with the step dt), (E, N-1)."""
    speed, accel = obs.speed_mps[:, 1:], obs.accel_mps2[:, 1:]
    e = obs.radar_gap_m[:, 1:] - desired_gap_m(speed, platoon)
    e_dot = obs.radar_rel_speed_mps[:, 1:] - platoon.headway_s * accel
    u_prev = obs.last_command_mps2[:, 1:]
    target = kp * e + kd * e_dot + feed_forward_mps2
    h = max(platoon.headway_s, platoon.dt_s)
    return u_prev + (platoon.dt_s / h) * (target - u_prev)


class Dcacc:
    """Radar-only Ploeg CACC with the estimated predecessor acceleration; filter state per (env, follower)."""

    def __init__(self, cfg: DcaccConfig, platoon: PlatoonConfig):
        self.cfg, self.platoon = cfg, platoon
        self.estimator = PredecessorAccelEstimator(cfg.kalman, platoon.dt_s)

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        self.estimator.reset(n_envs, n_vehicles, env_mask)

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        e, n = obs.n_envs, obs.n_vehicles
        a_hat = self.estimator.estimate(obs)
        u = ploeg_law(obs, self.cfg.kp, self.cfg.kd, a_hat, self.platoon)
        return u, np.zeros((e, n, n), dtype=np.int8)
