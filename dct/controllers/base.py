"""The controller interface shared by classical controllers and trained policies, and the factory."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from dct.platoon.observe import Observation


class Controller(Protocol):
    """Decides every follower's command from an Observation of E envs."""

    def reset(self, n_envs: int, n_vehicles: int, env_mask: np.ndarray | None = None) -> None:
        """Forget per-episode memory (all envs, or those in env_mask)."""

    def act(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        """Commands (E, N-1) in m/s² and the adjacency (E, N, N) [sender][receiver] the decision used."""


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


def make_controller(recipe):
    """A non-learning controller for the recipe's algo section."""
    from dct.controllers.acc import Acc
    from dct.controllers.cacc import PathCacc, PloegCacc
    from dct.controllers.dwoc import Dwoc

    table = {"acc": Acc, "path-cacc": PathCacc, "ploeg-cacc": PloegCacc, "dwoc": Dwoc}
    return table[recipe.algo.name](recipe.algo, recipe.platoon)
