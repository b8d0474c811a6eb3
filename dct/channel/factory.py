"""Build the channel a recipe asks for (model + optional impairment layer)."""

from __future__ import annotations

from dct.channel.abstract import AbstractChannel
from dct.channel.base import Channel
from dct.channel.cv2x import Cv2xChannel
from dct.channel.ideal import IdealChannel
from dct.channel.impair import ImpairedChannel, impair_active
from dct.core.errors import RecipeError
from dct.core.recipe import BackgroundConfig, ChannelConfig


def make_channel(
    channel_cfg: ChannelConfig, dt_s: float, background: BackgroundConfig | None = None, kernel: str = "numpy",
) -> Channel:
    """The recipe's channel model, wrapped in an ImpairedChannel when any impairment kind is not 'none'.

    background (the recipe's sim.background) is the traffic the cv2x channel draws when the simulator
    provides none (the numpy backend); None: no background. kernel (a resolved sim.kernel, numpy or
    numba) picks who computes the cv2x links and the abstract model's loss and delays (the ideal model and
the impairment layer have no per-step arithmetic worth compiling).
    """
    if channel_cfg.model == "ideal":
        base: Channel = IdealChannel()
    elif channel_cfg.model == "abstract":
        base = AbstractChannel(channel_cfg.abstract, kernel)
    elif channel_cfg.model == "cv2x":
        base = Cv2xChannel(channel_cfg.cv2x, dt_s, background, kernel=kernel)
    else:  # unreachable: the recipe validates the literal
        raise RecipeError(f"channel.model: unknown model {channel_cfg.model!r}")
    if impair_active(channel_cfg.impair):
        return ImpairedChannel(base, channel_cfg.impair)
    return base
