"""Per-step log messages -> one stacked-array EpisodeTrace per (env, episode)."""

from __future__ import annotations

import gc
import itertools
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from operator import itemgetter

import numpy as np

from dct.errors import LogCorrupt

_chain = itertools.chain.from_iterable

STATE_TOPIC = "/platoon/state"
DELAY_TOPIC = "/comm/delay"
DROP_TOPIC = "/comm/drop"
ADJ_TOPIC = "/comm/adjacency"
EPISODE_TOPIC = "/train/episode"

_HEAD = ("env", "episode", "step")
# /platoon/state vector fields, all (T, N) float; the second group is null (NaN) for the leader.
_FULL_VECTORS = ("position_m", "speed_mps", "accel_mps2", "command_mps2")
_NULLABLE_VECTORS = ("gap_m", "spacing_error_m", "speed_error_mps", "reward")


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


@contextmanager
def _gc_paused():
    """Pause the cyclic GC: converting a big log allocates millions of containers, and each full
    collection would rescan the log's millions of message dicts (about 25 % of the time)."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _keys(dicts: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(env, episode, step) columns of a topic's messages."""
    return tuple(np.fromiter(map(itemgetter(k), dicts), dtype=np.int64, count=len(dicts)) for k in _HEAD)


def _flat(dicts: list[dict], fields: tuple[str, ...], depth: int):
    """One iterator over the values of `fields` of every message, nested lists `depth` deep flattened."""
    flat = map(itemgetter(*fields), dicts) if len(fields) > 1 else map(itemgetter(fields[0]), dicts)
    for _ in range(depth + (len(fields) > 1)):
        flat = _chain(flat)
    return flat


def _floats(
    dicts: list[dict], fields: tuple[str, ...], shape: tuple[int, ...], dtype=np.float64
) -> np.ndarray:
    """Fields of nested float lists (None = null -> NaN) -> (M, len(fields), *shape)."""
    out_shape = (len(dicts), len(fields), *shape)
    try:
        try:
            # fromiter is ~3x faster than np.array(list) but refuses None; it fails at the first null
            values = np.fromiter(_flat(dicts, fields, len(shape)), dtype=dtype)
        except TypeError:
            values = np.array(list(_flat(dicts, fields, len(shape))), dtype=dtype)
        return values.reshape(out_shape)
    except (TypeError, ValueError) as exc:
        raise LogCorrupt(f"fields {fields} have wrong types or inconsistent lengths across messages") from exc


def _exact(dicts: list[dict], field: str, shape: tuple[int, ...], dtype) -> np.ndarray:
    """A field of nested lists without nulls (bools, ints) -> (M, *shape)."""
    try:
        values = np.fromiter(_flat(dicts, (field,), len(shape)), dtype=dtype)
        return values.reshape((len(dicts), *shape))
    except (ValueError, TypeError) as exc:
        raise LogCorrupt(f"field {field!r} has null values or inconsistent lengths") from exc


def _row_keys(env: np.ndarray, episode: np.ndarray, step: np.ndarray, n_ep: int, n_step: int) -> np.ndarray:
    return (env * n_ep + episode) * n_step + step


def _align(state_keys: np.ndarray, other_keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each state row: the row of `other` logged for the same (env, episode, step), and whether one exists."""
    if other_keys.shape == state_keys.shape and np.array_equal(other_keys, state_keys):
        return np.arange(state_keys.size), np.ones(state_keys.size, bool)  # the writer's usual layout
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
    if not messages.get(STATE_TOPIC):
        return []
    with _gc_paused():
        return _episodes(messages, topics)


def _episodes(messages: dict[str, list[tuple[int, dict]]], topics: Sequence[str]) -> list[EpisodeTrace]:
    state = list(map(itemgetter(1), messages[STATE_TOPIC]))
    comm = {
        t: list(map(itemgetter(1), messages.get(t) or []))
        for t in topics
        if t in (DELAY_TOPIC, DROP_TOPIC, ADJ_TOPIC)
    }
    try:
        env, episode, step = _keys(state)
        comm_keys = {t: _keys(d) for t, d in comm.items() if d}
        n = len(state[0]["speed_mps"])
        t_s = _floats(state, ("t_s",), ())[:, 0]
        full = _floats(state, _FULL_VECTORS, (n,))
        nullable = _floats(state, _NULLABLE_VECTORS, (n,))
        collided = np.fromiter((m.get("collided", False) for m in state), dtype=bool, count=len(state))
    except (KeyError, TypeError) as exc:
        raise LogCorrupt(f"a step message lacks a field or has a wrong type: {exc}") from exc

    n_ep = int(max([episode.max()] + [k[1].max() for k in comm_keys.values()])) + 1
    n_step = int(max([step.max()] + [k[2].max() for k in comm_keys.values()])) + 1
    keys = _row_keys(env, episode, step, n_ep, n_step)

    # Groups in order of first appearance; rows within a group stay in log order (stable sort).
    group_keys = env * n_ep + episode
    uniq, first, inverse = np.unique(group_keys, return_index=True, return_inverse=True)
    rank = np.empty(uniq.size, np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(uniq.size)
    g = rank[inverse]
    order = np.argsort(g, kind="stable")
    bounds = np.cumsum(np.bincount(g, minlength=uniq.size))[:-1]

    def matched(topic: str, field: str, dtype, fill) -> tuple[np.ndarray, np.ndarray]:
        """The topic's (N, N) field for every state row, already in group order (one gather)."""
        dicts = comm.get(topic) or []
        if not dicts:
            return np.full((len(state), n, n), fill, dtype=dtype), np.zeros(len(state), bool)
        try:
            values = (
                _floats(dicts, (field,), (n, n), dtype)[:, 0]
                if np.issubdtype(dtype, np.floating)
                else _exact(dicts, field, (n, n), dtype)
            )
        except (KeyError, TypeError) as exc:
            raise LogCorrupt(f"{topic} message lacks a field or has a wrong type: {exc}") from exc
        idx, found = _align(keys, _row_keys(*comm_keys[topic], n_ep, n_step))
        idx, found = idx[order], found[order]
        out = values[idx]
        if not found.all():
            out[~found] = fill
        return out, found

    delay_ms, _ = matched(DELAY_TOPIC, "delay_ms", np.float32, np.nan)
    dropped, _ = matched(DROP_TOPIC, "dropped", bool, False)
    adjacency, adj_found = matched(ADJ_TOPIC, "adjacency", np.int8, 0)

    def split(a: np.ndarray, in_order: bool = False) -> list[np.ndarray]:
        return np.split(a if in_order else a[order], bounds)

    full_g, nullable_g = full[order], nullable[order]
    parts = {
        "step": split(step),
        "t_s": split(t_s),
        **{k: split(full_g[:, j], True) for j, k in enumerate(_FULL_VECTORS)},
        **{k: split(nullable_g[:, j], True) for j, k in enumerate(_NULLABLE_VECTORS)},
        "collided": split(collided),
        "delay_ms": split(delay_ms, True),
        "dropped": split(dropped, True),
        "adjacency": split(adjacency, True),
        "adjacency_logged": split(adj_found, True),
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
