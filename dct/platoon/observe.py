"""What each vehicle knows at a control instant: own state, local radar, and the samples its mailbox holds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# feature order of a broadcast sample X_j = {p, v, acc, t} (paper sec. IV-A)
SAMPLE_FIELDS = ("position_m", "speed_mps", "accel_mps2", "t_s")
P, V, A, T = range(4)


@dataclass(frozen=True)
class Observation:
    """Batched view of all E envs at one control instant; receivers are indexed on the last vehicle axis.

    held[e, s, r] is the newest sample receiver r holds from sender s, age_ms its age (NaN: none held),
    available whether it is held and no older than the channel's max_age_ms.
    """

    step: np.ndarray  # (E,) step within the episode
    position_m: np.ndarray  # (E, N) own true position (odometry)
    speed_mps: np.ndarray  # (E, N)
    accel_mps2: np.ndarray  # (E, N)
    last_command_mps2: np.ndarray  # (E, N) u_{t-1}
    radar_gap_m: np.ndarray  # (E, N) local sensing of the predecessor (NaN at the leader)
    radar_rel_speed_mps: np.ndarray  # (E, N) v_{i-1} - v_i by radar
    held: np.ndarray  # (E, N, N, 4) [sender][receiver]
    age_ms: np.ndarray  # (E, N, N)
    available: np.ndarray  # (E, N, N) bool

    @property
    def n_envs(self) -> int:
        return self.position_m.shape[0]

    @property
    def n_vehicles(self) -> int:
        return self.position_m.shape[1]

    def from_sender(self, sender_offset: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For every follower r (1..N-1): the held sample of vehicle r+sender_offset, its age and availability.

        Returns (sample (E, N-1, 4), age_ms (E, N-1), available (E, N-1)); senders outside the platoon are
        unavailable with NaN samples.
        """
        n = self.n_vehicles
        receivers = np.arange(1, n)
        senders = receivers + sender_offset
        ok = (senders >= 0) & (senders < n)
        s = np.clip(senders, 0, n - 1)
        sample = self.held[:, s, receivers].copy()
        age = self.age_ms[:, s, receivers].copy()
        avail = self.available[:, s, receivers] & ok
        sample[:, ~ok] = np.nan
        age[:, ~ok] = np.nan
        return sample, age, avail

    def from_leader(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The leader's held sample at every follower: (E, N-1, 4), (E, N-1), (E, N-1)."""
        receivers = np.arange(1, self.n_vehicles)
        return self.held[:, 0, receivers], self.age_ms[:, 0, receivers], self.available[:, 0, receivers]


def fresh(available: np.ndarray, age_ms: np.ndarray, max_age_ms: float) -> np.ndarray:
    """Held (available) and no older than max_age_ms; NaN (nothing held) is never fresh. The one staleness
    rule of the controllers that fall back when their V2V data go stale."""
    return available & (np.nan_to_num(age_ms, nan=np.inf) <= max_age_ms)


def extrapolate(sample: np.ndarray, age_s: np.ndarray) -> np.ndarray:
    """Constant-acceleration prediction of a held sample over its age: (..., 4) -> (..., 4) at 'now'."""
    age = np.nan_to_num(age_s)[..., None]
    out = sample.copy()
    out[..., P] = sample[..., P] + sample[..., V] * age[..., 0] + 0.5 * sample[..., A] * age[..., 0] ** 2
    out[..., V] = np.maximum(sample[..., V] + sample[..., A] * age[..., 0], 0.0)
    return out
