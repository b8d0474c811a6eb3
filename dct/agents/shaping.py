"""What a learner optimises beside the paper's reward: compression, crash price and its blame, smoothness.

Learner-side only: metrics and logs always use the paper's reward (platoon/reward.py). Two variants
(`train.shaping`): `paper` keeps dct's original learner (every reward compressed as -k·log1p(|r|/k),
a fixed crash price for all agents); `dct` is the documented improvement:

- a real knee: the reward is itself for |r| <= k and grows logarithmically beyond, -k·(1 + log(|r|/k)),
  continuous with slope 1 at the knee (small errors keep the paper's scale);
- the crash is priced at the compressed *worst reward the platoon can physically reach* (or
  train.crash_reward if that is worse) for the rest of the discounted episode, so a collision is worse
  than any continuation; with the original pricing it was cheaper than a diverged platoon driving on;
- the price goes to the vehicles involved (the one that hit and the one it hit); the others bootstrap
  from the state at the crash as if the episode had been truncated, so ending it is no gift to them.
"""

from __future__ import annotations

import numpy as np
import torch

from dct.core.recipe import PlatoonConfig, RewardConfig


def compress_log1p(reward: torch.Tensor, knee: float) -> torch.Tensor:
    """paper variant: -k·log(1 + |r|/k) for every reward (≈ r only for |r| << k)."""
    return -knee * torch.log1p(torch.as_tensor(reward).clamp_max(0.0).neg() / knee)


def compress_knee(reward: torch.Tensor, knee: float) -> torch.Tensor:
    """dct variant: r for |r| <= k, -k·(1 + log(|r|/k)) beyond (C¹ at the knee)."""
    mag = torch.as_tensor(reward).clamp_max(0.0).neg()
    return torch.where(mag <= knee, -mag, -knee * (1.0 + torch.log(mag.clamp_min(knee) / knee)))


def shaped_reward(reward: torch.Tensor, done: torch.Tensor, knee: float, crash: float, gamma: float) -> torch.Tensor:
    """paper variant: compressed reward; a collision also costs the compressed `crash` reward per step over
    the discounted future, for every agent of the platoon."""
    return compress_log1p(reward, knee) + done.unsqueeze(-1) * (compress_log1p(torch.tensor(crash), knee) / (1.0 - gamma))


def reward_floor(platoon: PlatoonConfig, weights: RewardConfig, window_steps: int) -> float:
    """The lowest per-step paper reward a follower can earn before any collision in an episode.

    Bounds: the gap stays positive, and it can grow at most by the leader's travel over the window from
    the widest desired gap, so |e_p| <= d0 + h·v_max + v_max·T·dt; |e_v| <= v_max (speeds lie in
    [0, v_max]); the normalised jerk term <= 1 (acceleration is bounded); ReLU(d_safe - gap) <= d_safe.
    """
    e_p = platoon.standstill_m + platoon.headway_s * platoon.speed_max_mps
    e_p += platoon.speed_max_mps * window_steps * platoon.dt_s + 5.0 * platoon.init_gap_noise_m  # 5 σ of the start noise
    return -(
        weights.w_gap * e_p**2 + weights.w_speed * platoon.speed_max_mps**2 + weights.w_jerk
        + weights.w_safe * platoon.d_safe_m
    )


def crash_value(floor: float, crash_reward: float, knee: float, gamma: float) -> float:
    """dct variant: the compressed value of a collision, min(crash_reward, floor) for ever after (discounted)."""
    worst = min(crash_reward, floor)
    return float(compress_knee(torch.tensor(worst, dtype=torch.float64), knee)) / (1.0 - gamma)


def priced_reward(reward: torch.Tensor, involved: torch.Tensor, knee: float, crash: float) -> torch.Tensor:
    """dct variant: knee-compressed reward, plus the crash value (crash_value) for the agents involved."""
    return compress_knee(reward, knee) + involved * crash


def involved_agents(gap_m: np.ndarray, terminated: np.ndarray) -> np.ndarray:
    """(E, N) gaps after a step, (E,) collision flags -> (E, N-1) bool: the followers in the collision.

    Follower i with gap <= 0 hit vehicle i-1: both are involved (the leader is not an agent). A collision
    the gaps do not show (a backend's own detection) is blamed on every follower.
    """
    hit = np.asarray(gap_m)[:, 1:] <= 0.0  # (E, A): agent a (vehicle a+1) ran into vehicle a
    involved = hit.copy()
    involved[:, :-1] |= hit[:, 1:]  # the vehicle that was hit, when it is a follower
    unseen = np.asarray(terminated, dtype=bool) & ~involved.any(axis=1)
    involved[unseen] = True
    return involved & np.asarray(terminated, dtype=bool)[:, None]


def smoothness_penalty(mean_now: torch.Tensor, mean_next: torch.Tensor, dt_s: float, weight: float) -> torch.Tensor:
    """CAPS-style temporal smoothness: weight · mean(((μ(o_t) - μ(o_{t+1})) / dt)²), the policy's command
    rate in (m/s³)² between consecutive replayed states."""
    return weight * (((mean_now - mean_next) / dt_s) ** 2).mean()

