"""The channel interface every model implements (ideal, abstract, cv2x) and what one step of it returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Background:
    """Background transmitters around the platoon of each env (interferers of the cv2x model), as a
    simulator that models traffic reports them (dct.sim.base.Simulator.background)."""

    x_m: np.ndarray  # (E, B) longitudinal position
    y_m: np.ndarray  # (E, B) lateral offset from the platoon's lane
    valid: np.ndarray  # (E, B) bool: padding slots are False


@dataclass(frozen=True)
class Transmission:
    """Outcome of every vehicle's broadcast in one step, indexed [env, sender, receiver].

    Diagonal entries (a vehicle to itself) are always delivered with zero delay.
    """

    delivered: np.ndarray  # (E, N, N) bool
    delay_ms: np.ndarray  # (E, N, N) float, transmission delay; nan where not delivered
    sinr_db: np.ndarray | None = None  # (E, N, N) where the model computes it


class Channel(Protocol):
    """A V2V channel over E envs of N vehicles each."""

    def reset(self, n_envs: int, n_vehicles: int, rng: np.random.Generator) -> None:
        """Start a new episode (all envs): draw fresh channel state from `rng`."""

    def transmit(
        self, step: int, position_m: np.ndarray, background: Background | None = None
    ) -> Transmission:
        """Every vehicle broadcasts once at `step`; position_m is (E, N) along the road."""
