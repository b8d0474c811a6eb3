"""What one vector-env step produces, as stacked arrays: the env writes it, the recorder and analysis read it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepArrays:
    """Everything one vector-env step logs, as stacked arrays (E envs, N vehicles)."""

    episode: np.ndarray  # (E,) int
    step: np.ndarray  # (E,) int, step index within the episode after this step
    t_s: np.ndarray  # (E,)
    position_m: np.ndarray  # (E, N)
    speed_mps: np.ndarray  # (E, N)
    accel_mps2: np.ndarray  # (E, N)
    command_mps2: np.ndarray  # (E, N) (leader: its own profile acceleration)
    gap_m: np.ndarray  # (E, N) nan for the leader
    spacing_error_m: np.ndarray  # (E, N) nan for the leader
    speed_error_mps: np.ndarray  # (E, N) nan for the leader
    reward: np.ndarray  # (E, N) nan for the leader
    collided: np.ndarray  # (E,) bool
    delay_ms: np.ndarray  # (E, N, N) nan: nothing held
    dropped: np.ndarray  # (E, N, N) bool
    adjacency: np.ndarray  # (E, N, N) {0,1}
    sinr_db: np.ndarray | None = None  # (E, N, N) nan where not modelled
    active: np.ndarray | None = None  # (E,) bool: which envs to log (None: all)
    safety_delta_mps2: np.ndarray | None = None  # (E, N) safety layer's change of u, nan leader; None: off
