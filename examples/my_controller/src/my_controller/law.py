"""A constant-time-gap PD law: u = kp (gap - d0 - h v) + kd (v_pred - v) + ka a_pred.

The gap and the relative speed come from the vehicle's own radar; the predecessor's acceleration is the
sample it last received over V2V, used only while that sample is younger than `max_age_ms`.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class PdConfig(BaseModel):
    """The recipe's algo section, less `name` (dct validates it with this model)."""

    model_config = ConfigDict(extra="forbid")

    kp: float = Field(0.2, gt=0, description="gain on the spacing error, 1/s^2")
    kd: float = Field(0.7, ge=0, description="gain on the relative speed, 1/s")
    ka: float = Field(0.5, ge=0, le=1, description="feed-forward gain on the predecessor's acceleration")
    max_age_ms: float = Field(300.0, gt=0, description="older V2V samples are not used, ms")


class PdController:
    """dct's Controller protocol: reset() per episode batch, act(obs) per control step."""

    Config = PdConfig

    def __init__(self, settings: PdConfig, recipe):
        self.cfg = settings
        self.standstill_m = recipe.platoon.standstill_m
        self.headway_s = recipe.platoon.headway_s

    def reset(self, n_envs, n_vehicles, env_mask=None):
        self.n_vehicles = n_vehicles  # the law is memoryless: nothing else to forget

    def act(self, obs):
        cfg = self.cfg
        speed = obs.speed_mps[:, 1:]
        spacing_error = obs.radar_gap_m[:, 1:] - self.standstill_m - self.headway_s * speed
        sample, age_ms, available = obs.from_sender(-1)
        fresh = available & (np.nan_to_num(age_ms, nan=np.inf) <= cfg.max_age_ms)
        pred_accel = np.where(fresh, np.nan_to_num(sample[..., 2]), 0.0)
        command = cfg.kp * spacing_error + cfg.kd * obs.radar_rel_speed_mps[:, 1:] + cfg.ka * pred_accel
        n_envs, n = obs.position_m.shape
        adjacency = np.zeros((n_envs, n, n))
        followers = np.arange(1, n)
        adjacency[:, followers - 1, followers] = fresh  # [sender][receiver]: the predecessor's link, when used
        return command, adjacency
