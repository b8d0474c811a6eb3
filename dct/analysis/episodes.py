"""Per-step log messages (schema v2, as the reader yields them) -> one stacked-array EpisodeTrace per (env, episode)."""

from __future__ import annotations

import gc
import itertools
from collections.abc import Iterable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path

import numpy as np

from dct.core.errors import LogCorrupt
from dct.record.batch import BATCH_TOPIC, Batch
from dct.record.schemas import NO_SAMPLE_MS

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
SAFETY_FIELD = "safety_delta_mps2"  # only in logs of runs with the safety layer on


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
    safety_delta_mps2: np.ndarray | None = None  # (T, N) safety layer's change of u (NaN leader); None: off
    finished: bool = True  # False: no /train/episode summary closed it (a fragment of a cut log)

    @property
    def n_steps(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def n_vehicles(self) -> int:
        return int(self.speed_mps.shape[1])


@contextmanager
def _gc_paused():
    """Pause the cyclic GC: converting a big log allocates millions of containers, and each
    collection would rescan every message dict still alive (a large share of the time)."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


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


# comm topic -> (field, dtype, value where not logged)
_COMM = {
    DELAY_TOPIC: ("delay_ms", np.float32, np.nan),
    DROP_TOPIC: ("dropped", np.bool_, False),
    ADJ_TOPIC: ("adjacency", np.int8, 0),
}
_BATCH = 50_000  # messages converted at once: bounds the Python objects alive during conversion


def _rows(dicts: list[dict], field: str, n: int, dtype) -> np.ndarray:
    """A v2 matrix field (rows[receiver][field][sender]) of every message -> (M, sender, receiver)."""
    flat = _chain(map(itemgetter(field), _chain(map(itemgetter("rows"), dicts))))
    try:
        values = np.fromiter(flat, dtype=dtype).reshape((len(dicts), n, n))
    except (ValueError, TypeError) as exc:
        raise LogCorrupt(f"field {field!r} has wrong types or inconsistent lengths across messages") from exc
    return np.ascontiguousarray(values.transpose(0, 2, 1))


def _columns(topic: str, dicts: list[dict]) -> dict[str, np.ndarray]:
    """One batch of a step topic's v2 messages -> column arrays (keys env/episode/step plus the values)."""
    try:
        cols = {k: np.fromiter(map(itemgetter(k), dicts), dtype=np.int64, count=len(dicts)) for k in _HEAD}
        if topic == STATE_TOPIC:
            n = len(dicts[0]["speed_mps"])
            cols["t_s"] = _floats(dicts, ("t_s",), ())[:, 0]
            cols["full"] = _floats(dicts, _FULL_VECTORS, (n,))
            nullable = _floats(dicts, _NULLABLE_VECTORS, (n,))
            has_predecessor = _exact(dicts, "has_predecessor", (n,), bool)
            nullable[np.broadcast_to(~has_predecessor[:, None, :], nullable.shape)] = np.nan
            cols["nullable"] = nullable
            cols["collided"] = np.fromiter(
                (m.get("collided", False) for m in dicts), dtype=bool, count=len(dicts)
            )
            if SAFETY_FIELD in dicts[0]:
                safety = _floats(dicts, (SAFETY_FIELD,), (n,))[:, 0]
                safety[~has_predecessor] = np.nan  # the leader's 0 placeholder
                cols[SAFETY_FIELD] = safety
        else:
            field, dtype, _ = _COMM[topic]
            n = len(dicts[0]["rows"])
            values = _rows(dicts, field, n, dtype)
            if topic == DELAY_TOPIC:
                values[values == NO_SAMPLE_MS] = np.nan
            cols["values"] = values
    except (KeyError, TypeError, IndexError) as exc:
        raise LogCorrupt(f"a {topic} message lacks a field or has a wrong type: {exc}") from exc
    return cols


def _batch_columns(batch: Batch, topics: set[str]) -> dict[str, dict[str, np.ndarray]]:
    """A /platoon/batch message -> the columns _columns makes of the JSON messages of the same rows."""
    a = batch.arrays
    head = {"env": batch.env, "episode": a.episode, "step": a.step}
    out: dict[str, dict[str, np.ndarray]] = {}
    if STATE_TOPIC in topics:
        state = {
            **head,
            "t_s": a.t_s,
            "full": np.stack([getattr(a, k) for k in _FULL_VECTORS], axis=1),
            "nullable": np.stack([getattr(a, k) for k in _NULLABLE_VECTORS], axis=1),
            "collided": a.collided,
        }
        if a.safety_delta_mps2 is not None:
            state[SAFETY_FIELD] = a.safety_delta_mps2
        out[STATE_TOPIC] = state
    for topic, (field, dtype, _) in _COMM.items():
        if topic in topics:
            out[topic] = {**head, "values": getattr(a, field).astype(dtype)}
    return out


class _Collector:
    """Accumulates messages topic by topic and converts them to columns a batch at a time.

    Every row gets a sequence number in the order it was added (a column "seq"), so JSON messages
    still waiting to be converted and /platoon/batch rows (converted at once) end up in log order."""

    def __init__(self, topics: Sequence[str]):
        self.wanted = {STATE_TOPIC, *(t for t in topics if t in _COMM)}
        self.pending: dict[str, list[dict]] = {t: [] for t in self.wanted}
        self.pending_seq: dict[str, list[int]] = {t: [] for t in self.wanted}
        self.done: dict[str, list[dict[str, np.ndarray]]] = {t: [] for t in self.wanted}
        self.summaries: dict[tuple[int, int], dict] = {}
        self.seq = 0

    def add(self, topic: str, msg) -> None:
        pending = self.pending.get(topic)
        if pending is not None:
            pending.append(msg)
            self.pending_seq[topic].append(self.seq)
            self.seq += 1
            if len(pending) >= _BATCH:
                self.flush(topic)
        elif topic == BATCH_TOPIC:
            rows = int(msg.env.shape[0])
            seq = np.arange(self.seq, self.seq + rows)
            self.seq += rows
            for name, cols in _batch_columns(msg, self.wanted).items():
                self.done[name].append({**cols, "seq": seq})
        elif topic == EPISODE_TOPIC:
            self.summaries[(msg["env"], msg["episode"])] = msg

    def add_all(self, topic: str, msgs: Sequence[tuple[int, dict]]) -> None:
        if topic in self.wanted:
            for lo in range(0, len(msgs), _BATCH):
                part = list(map(itemgetter(1), msgs[lo : lo + _BATCH]))
                seq = np.arange(self.seq, self.seq + len(part))
                self.seq += len(part)
                self.done[topic].append({**_columns(topic, part), "seq": seq})
        elif topic == EPISODE_TOPIC:
            for _, msg in msgs:
                self.summaries[(msg["env"], msg["episode"])] = msg

    def flush(self, topic: str) -> None:
        if self.pending[topic]:
            seq = np.array(self.pending_seq[topic], dtype=np.int64)
            self.done[topic].append({**_columns(topic, self.pending[topic]), "seq": seq})
            self.pending[topic], self.pending_seq[topic] = [], []

    def traces(self) -> list[EpisodeTrace]:
        for topic in self.wanted:
            self.flush(topic)
        merged = {}
        for topic, batches in self.done.items():
            if batches:
                keys = set(batches[0])
                if any(set(b) != keys for b in batches):  # e.g. the safety field in some rows only
                    raise LogCorrupt(f"{topic}: messages disagree on their fields")
                try:
                    cols = {k: np.concatenate([b[k] for b in batches]) for k in batches[0]}
                except ValueError as exc:
                    raise LogCorrupt(f"{topic}: messages disagree on the number of vehicles") from exc
                seq = cols.pop("seq")
                if seq.size > 1 and (np.diff(seq) < 0).any():  # batch rows before JSON rows still pending
                    order = np.argsort(seq, kind="stable")
                    cols = {k: v[order] for k, v in cols.items()}
                merged[topic] = cols
        self.done = {t: [] for t in self.wanted}
        if STATE_TOPIC not in merged:
            return []
        return _group(merged, self.summaries)


def episodes_from_messages(
    messages: dict[str, list[tuple[int, dict]]], topics: Sequence[str] = tuple(_COMM)
) -> list[EpisodeTrace]:
    """Group the per-step messages (topic -> [(log_time_ns, msg)]) by (env, episode), in order of
    first appearance in the log.

    `topics` names the communication topics to convert; leaving one out skips its cost and fills its
    arrays as "not logged" (delay NaN, dropped False, adjacency 0). Steps stay in log order; a comm
    message is matched to its state message by (env, episode, step). profile/seed come from the
    episode's /train/episode summary when there is one.
    """
    collector = _Collector(topics)
    with _gc_paused():
        for topic, msgs in messages.items():
            collector.add_all(topic, msgs)
        return collector.traces()


def episodes_from_stream(
    items: Iterable[tuple[str, int, dict]], topics: Sequence[str] = tuple(_COMM)
) -> list[EpisodeTrace]:
    """As episodes_from_messages, from (topic, log_time_ns, msg) items such as
    dct.record.reader.iter_messages yields: the log's dicts are converted in batches and dropped,
    so a 1,000,000-step log never sits in memory as Python objects."""
    collector = _Collector(topics)
    with _gc_paused():
        for topic, _, msg in items:
            collector.add(topic, msg)
        return collector.traces()


def episodes_from_run(
    run_dir: str | Path, topics: Sequence[str] = tuple(_COMM), health: list | None = None
) -> list[EpisodeTrace]:
    """The traces of every log segment of a run, streamed (only the topics needed are decoded).
    An unfinished or damaged segment ends at its last complete chunk, as iter_messages does; each
    segment's SegmentHealth goes to `health` when given (the caller says what was lost)."""
    from dct.record.reader import iter_messages, log_segments

    run_dir = Path(run_dir)
    segments = log_segments(run_dir) if run_dir.is_dir() else []
    if not segments:
        raise LogCorrupt(f"no log.mcap in {run_dir}")
    # /platoon/batch by name: its rows come as arrays, not as the JSON messages they stand for
    wanted = (STATE_TOPIC, EPISODE_TOPIC, BATCH_TOPIC, *(t for t in topics if t in _COMM))
    return episodes_from_stream(_chain(iter_messages(seg, wanted, health) for seg in segments), topics)


def _group(
    cols: dict[str, dict[str, np.ndarray]], summaries: dict[tuple[int, int], dict]
) -> list[EpisodeTrace]:
    """Column arrays of every topic -> traces: comm rows matched to state rows, then split per episode."""
    state = cols[STATE_TOPIC]
    env, episode, step = (state[k] for k in _HEAD)
    rows, n = state["full"].shape[0], state["full"].shape[-1]
    n_ep = int(max(c["episode"].max() for c in cols.values())) + 1
    n_step = int(max(c["step"].max() for c in cols.values())) + 1
    keys = _row_keys(env, episode, step, n_ep, n_step)

    # Groups in order of first appearance; rows within a group stay in log order (stable sort).
    group_keys = env * n_ep + episode
    uniq, first, inverse = np.unique(group_keys, return_index=True, return_inverse=True)
    rank = np.empty(uniq.size, np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(uniq.size)
    g = rank[inverse]
    order = np.argsort(g, kind="stable")
    bounds = np.cumsum(np.bincount(g, minlength=uniq.size))[:-1]

    def matched(topic: str) -> tuple[np.ndarray, np.ndarray]:
        """The topic's (N, N) matrix for every state row, already in group order (one gather)."""
        _, dtype, fill = _COMM[topic]
        c = cols.get(topic)
        if c is None:
            return np.full((rows, n, n), fill, dtype=dtype), np.zeros(rows, bool)
        if c["values"].shape[1:] != (n, n):
            raise LogCorrupt(f"{topic} has {c['values'].shape[1]} vehicles, /platoon/state {n}")
        idx, found = _align(keys, _row_keys(c["env"], c["episode"], c["step"], n_ep, n_step))
        idx, found = idx[order], found[order]
        out = c["values"][idx]
        if not found.all():
            out[~found] = fill
        return out, found

    delay_ms, _ = matched(DELAY_TOPIC)
    dropped, _ = matched(DROP_TOPIC)
    adjacency, adj_found = matched(ADJ_TOPIC)

    def split(a: np.ndarray, in_order: bool = False) -> list[np.ndarray]:
        return np.split(a if in_order else a[order], bounds)

    full_g, nullable_g = state["full"][order], state["nullable"][order]
    parts = {
        "step": split(step),
        "t_s": split(state["t_s"]),
        **{k: split(full_g[:, j], True) for j, k in enumerate(_FULL_VECTORS)},
        **{k: split(nullable_g[:, j], True) for j, k in enumerate(_NULLABLE_VECTORS)},
        "collided": split(state["collided"]),
        "delay_ms": split(delay_ms, True),
        "dropped": split(dropped, True),
        "adjacency": split(adjacency, True),
        "adjacency_logged": split(adj_found, True),
    }
    if SAFETY_FIELD in state:
        parts[SAFETY_FIELD] = split(state[SAFETY_FIELD])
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
                finished=key in summaries,
                **{k: v[gi] for k, v in parts.items()},
            )
        )
    return traces


def _row_keys(env: np.ndarray, episode: np.ndarray, step: np.ndarray, n_ep: int, n_step: int) -> np.ndarray:
    return (env * n_ep + episode) * n_step + step


def _align(state_keys: np.ndarray, other_keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each state row: the row of `other` logged for the same (env, episode, step), and whether one exists."""
    if other_keys.shape == state_keys.shape and np.array_equal(other_keys, state_keys):
        return np.arange(state_keys.size), np.ones(state_keys.size, bool)  # the writer's usual layout
    uniq, first = np.unique(other_keys, return_index=True)
    pos = np.clip(np.searchsorted(uniq, state_keys), 0, uniq.size - 1)
    found = uniq[pos] == state_keys
    return first[pos], found
