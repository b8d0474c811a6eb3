"""Which received samples a classical controller used, as an adjacency matrix [sender][receiver]."""

from __future__ import annotations

import numpy as np


def received_adjacency(n_envs: int, n_vehicles: int, used: dict[int, np.ndarray]) -> np.ndarray:
    """Adjacency from {sender offset: (E, N-1) bool used by follower r} (offset -1: predecessor)."""
    adj = np.zeros((n_envs, n_vehicles, n_vehicles), dtype=np.int8)
    receivers = np.arange(1, n_vehicles)
    for offset, mask in used.items():
        senders = receivers + offset
        ok = (senders >= 0) & (senders < n_vehicles)
        adj[:, senders[ok], receivers[ok]] = mask[:, ok]
    return adj


def leader_adjacency(adj: np.ndarray, used: np.ndarray) -> np.ndarray:
    """Mark the leader (sender 0) as used by follower r where used (E, N-1)."""
    adj[:, 0, 1:] |= used.astype(np.int8)
    return adj
