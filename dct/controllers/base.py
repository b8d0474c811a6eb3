"""The controller interface shared by classical controllers and trained policies."""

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

