"""Per-step log messages -> one stacked-array EpisodeTrace per (env, episode)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dct.errors import LogCorrupt

_chain = itertools.chain.from_iterable

STATE_TOPIC = "/platoon/state"
DELAY_TOPIC = "/comm/delay"
DROP_TOPIC = "/comm/drop"
ADJ_TOPIC = "/comm/adjacency"
EPISODE_TOPIC = "/train/episode"

# /platoon/state vector fields, all (T, N) float with NaN where the log has null.
_STATE_VECTORS = (
    "position_m",
    "speed_mps",
    "accel_mps2",
    "command_mps2",
    "gap_m",
    "spacing_error_m",
    "speed_error_mps",
    "reward",
)


@dataclass(frozen=True)
class EpisodeTrace:
    """One episode of one env as arrays over its T logged steps (N vehicles, 0 = leader)."""

    env: int
    episode: int
    profile: str | None
    seed: int | None
    step: np.ndarray  # (T,) int
    t_s: np.ndarray  # (T,)
    position_m: np.ndarray  # (T, N)
    speed_mps: np.ndarray  # (T, N)
    accel_mps2: np.ndarray  # (T, N)
    command_mps2: np.ndarray  # (T, N)
    gap_m: np.ndarray  # (T, N) NaN for the leader
    spacing_error_m: np.ndarray  # (T, N) NaN for the leader
    speed_error_mps: np.ndarray  # (T, N) NaN for the leader
    reward: np.ndarray  # (T, N) NaN for the leader
    collided: np.ndarray  # (T,) bool
    delay_ms: np.ndarray  # (T, N, N) [sender][receiver], NaN: nothing held / not logged
    dropped: np.ndarray  # (T, N, N) bool
    adjacency: np.ndarray  # (T, N, N) int8 {0,1}
    adjacency_logged: np.ndarray  # (T,) bool: an /comm/adjacency message exists for this step

    @property
    def n_steps(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def n_vehicles(self) -> int:
        return int(self.speed_mps.shape[1])


def _ints(msgs: Sequence[tuple[int, dict]], key: str) -> np.ndarray:
    return np.fromiter((m[key] for _, m in msgs), dtype=np.int64, count=len(msgs))


def _floats(
    msgs: Sequence[tuple[int, dict]], key: str, shape: tuple[int, ...], dtype=np.float64
) -> np.ndarray:
    """Nested lists (None = null) -> (M, *shape) float array; one flat conversion is the fast path."""
    flat: object = (m[key] for _, m in msgs)
    for _ in shape:
        flat = _chain(flat)
    values = np.array(list(flat), dtype=dtype)  # None -> NaN
    try:
        return values.reshape((len(msgs), *shape))
    except ValueError as exc:
        raise LogCorrupt(f"field {key!r} has inconsistent lengths across messages") from exc


def _exact(msgs: Sequence[tuple[int, dict]], key: str, shape: tuple[int, ...], dtype) -> np.ndarray:
    """Nested lists without nulls (bools, ints) -> (M, *shape) array via fromiter."""
    flat: object = (m[key] for _, m in msgs)
    for _ in shape:
        flat = _chain(flat)
    count = len(msgs) * int(np.prod(shape))
    try:
        return np.fromiter(flat, dtype=dtype, count=count).reshape((len(msgs), *shape))
    except (ValueError, TypeError) as exc:
        raise LogCorrupt(f"field {key!r} has inconsistent lengths or null values") from exc


def _row_keys(env: np.ndarray, episode: np.ndarray, step: np.ndarray, n_ep: int, n_step: int) -> np.ndarray:
    return (env * n_ep + episode) * n_step + step


def _align(state_keys: np.ndarray, other_keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each state row: the row of `other` logged for the same (env, episode, step), and whether one exists."""
    uniq, first = np.unique(other_keys, return_index=True)
    if uniq.size == 0:
        return np.zeros(state_keys.shape, np.int64), np.zeros(state_keys.shape, bool)
    pos = np.clip(np.searchsorted(uniq, state_keys), 0, uniq.size - 1)
    found = uniq[pos] == state_keys
    return first[pos], found


def episodes_from_messages(
    messages: dict[str, list[tuple[int, dict]]], topics: Sequence[str] = (DELAY_TOPIC, DROP_TOPIC, ADJ_TOPIC)
) -> list[EpisodeTrace]:
    """Group the per-step messages by (env, episode), in order of first appearance in the log.

    `topics` names the communication topics to convert; leaving one out skips its cost and fills its
    arrays as "not logged" (delay NaN, dropped False, adjacency 0). Steps are in log order; a comm
    message is matched to its state message by (env, episode, step).
    """
    state = messages.get(STATE_TOPIC) or []
    if not state:
        return []
    try:
        env, episode, step = (_ints(state, k) for k in ("env", "episode", "step"))
        n = len(state[0][1]["speed_mps"])
        t_s = _floats(state, "t_s", ())
        vectors = {k: _floats(state, k, (n,)) for k in _STATE_VECTORS}
        collided = np.fromiter((m.get("collided", False) for _, m in state), dtype=bool, count=len(state))
    except (KeyError, TypeError) as exc:
        raise LogCorrupt(f"/platoon/state message lacks a field or has a wrong type: {exc}") from exc

    comm = {t: messages.get(t) or [] for t in topics if t in (DELAY_TOPIC, DROP_TOPIC, ADJ_TOPIC)}
    n_ep = int(max([episode.max()] + [max(m["episode"] for _, m in c) for c in comm.values() if c])) + 1
    n_step = int(max([step.max()] + [max(m["step"] for _, m in c) for c in comm.values() if c])) + 1
    keys = _row_keys(env, episode, step, n_ep, n_step)
    rows = len(state)

    def matched(topic: str, key: str, dtype, fill, converter) -> tuple[np.ndarray, np.ndarray]:
        out = np.full((rows, n, n), fill, dtype=dtype)
        msgs = comm.get(topic) or []
        if not msgs:
            return out, np.zeros(rows, bool)
        try:
            other = _row_keys(*(_ints(msgs, k) for k in ("env", "episode", "step")), n_ep, n_step)
            values = converter(msgs, key, (n, n), dtype)
        except (KeyError, TypeError) as exc:
            raise LogCorrupt(f"{topic} message lacks a field or has a wrong type: {exc}") from exc
        idx, found = _align(keys, other)
        out[found] = values[idx[found]]
        return out, found

    delay_ms, _ = matched(DELAY_TOPIC, "delay_ms", np.float32, np.nan, _floats)
    dropped, _ = matched(DROP_TOPIC, "dropped", bool, False, _exact)
    adjacency, adj_found = matched(ADJ_TOPIC, "adjacency", np.int8, 0, _exact)

    # Groups in order of first appearance; rows within a group stay in log order (stable sort).
    group_keys = env * n_ep + episode
    uniq, first, inverse = np.unique(group_keys, return_index=True, return_inverse=True)
    rank = np.empty(uniq.size, np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(uniq.size)
    g = rank[inverse]
    order = np.argsort(g, kind="stable")
    bounds = np.cumsum(np.bincount(g, minlength=uniq.size))[:-1]

    def split(a: np.ndarray) -> list[np.ndarray]:
        return np.split(a[order], bounds)

    parts = {
        "step": split(step),
        "t_s": split(t_s),
        **{k: split(v) for k, v in vectors.items()},
        "collided": split(collided),
        "delay_ms": split(delay_ms),
        "dropped": split(dropped),
        "adjacency": split(adjacency),
        "adjacency_logged": split(adj_found),
    }
    summaries = {(m["env"], m["episode"]): m for _, m in messages.get(EPISODE_TOPIC) or []}
    heads = order[np.concatenate([[0], bounds])]
    traces = []
    for gi, row in enumerate(heads):
        key = (int(env[row]), int(episode[row]))
        summary = summaries.get(key, {})
        traces.append(
            EpisodeTrace(
                env=key[0],
                episode=key[1],
                profile=summary.get("profile"),
                seed=summary.get("seed"),
                **{k: v[gi] for k, v in parts.items()},
            )
        )
    return traces
