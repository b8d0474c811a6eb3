"""One root seed -> independent, named random streams (leader, channel, sim, torch, SUMO, blackout, ...)."""

from __future__ import annotations

import hashlib

import numpy as np

STREAMS = ("leader", "channel", "sim", "torch", "sumo", "policy", "buffer", "blackout")


def stream_seed(root_seed: int, stream: str, *extra: int) -> int:
    """A 63-bit seed for `stream`, independent of every other stream of the same root seed."""
    text = ":".join([str(int(root_seed)), stream, *(str(int(e)) for e in extra)])
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "little") >> 1


def rng(root_seed: int, stream: str, *extra: int) -> np.random.Generator:
    """A numpy Generator for one named stream of a root seed."""
    return np.random.default_rng(stream_seed(root_seed, stream, *extra))
