"""The base of every recipe section: frozen, unknown fields refused, every float finite (no nan / inf)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
