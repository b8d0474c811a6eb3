"""Logs written before schema v2 (`dct.PlatoonState` ...): their messages upgraded to the v2 layout on reading."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dct.record.messages import (
    adjacency_message,
    delay_message,
    drop_message,
    episode_message,
    state_message,
    train_update_message,
)
from dct.record.schemas import PREDECESSOR_VECTORS, STATE_VECTORS

_HEAD = ("env", "episode", "step")


def _head(msg: dict) -> dict:
    return {k: msg[k] for k in _HEAD}


def _matrix(rows: list, dtype=np.float64) -> np.ndarray:
    """v1 nested [sender][receiver] lists (None = null) -> an array (NaN where null)."""
    return np.array(rows, dtype=dtype)


def _state(msg: dict) -> dict:
    vectors = {k: np.array(msg[k], dtype=np.float64) for k in (*STATE_VECTORS, *PREDECESSOR_VECTORS)}
    return state_message(_head(msg), msg["t_s"], vectors, msg.get("collided", False))


def _delay(msg: dict) -> dict:
    return delay_message(_head(msg), _matrix(msg["delay_ms"]))


def _drop(msg: dict) -> dict:
    sinr = msg.get("sinr_db")
    return drop_message(_head(msg), _matrix(msg["dropped"], bool), None if sinr is None else _matrix(sinr))


def _adjacency(msg: dict) -> dict:
    return adjacency_message(_head(msg), _matrix(msg["adjacency"], np.int64))


# v1 schema name -> its messages' upgrade to v2
UPGRADES: dict[str, Callable[[dict], dict]] = {
    "dct.PlatoonState": _state,
    "dct.CommDelay": _delay,
    "dct.CommDrop": _drop,
    "dct.Adjacency": _adjacency,
    "dct.TrainUpdate": train_update_message,
    "dct.EpisodeSummary": episode_message,
}
