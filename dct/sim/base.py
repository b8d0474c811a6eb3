"""The simulator interface: the env computes speeds from the CAV model, a backend moves the vehicles."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from dct.channel.base import Background  # what the simulator hands the channel: its interferers


class Simulator(Protocol):
    """E platoons of N vehicles on their own roads; positions along the road in metres."""

    def reset(self, env_mask: np.ndarray, position_m: np.ndarray, speed_mps: np.ndarray) -> None:
        """(Re)place the vehicles of the envs in env_mask (E,) at position_m/speed_mps (E, N)."""

    def step(self, speed_next_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance one step with every vehicle's new speed (E, N); returns (position_m (E, N), collided (E,))."""

    def background(self) -> Background | None:
        """Background traffic around each platoon (interferers for the cv2x channel), if simulated."""

    def close(self) -> None:
        """Release the simulator; nothing may be left running."""
