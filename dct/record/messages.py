"""One env's arrays -> the v2 messages of schemas.py as plain dicts (the readable reference of the writer)."""

from __future__ import annotations

import numpy as np

from dct.record.schemas import NO_SAMPLE_MS, PREDECESSOR_VECTORS, STATE_VECTORS, StepArrays


def _floats(a: np.ndarray, ndigits: int = 6) -> list:
    """Rounded to keep logs small; a non-finite value (the simulator makes none) stays NaN -> null."""
    return np.round(np.asarray(a, dtype=np.float64), ndigits).tolist()


def _nan_to_none(values: list) -> list:
    return [None if v != v else v for v in values]


def state_message(
    head: dict, t_s: float, vectors: dict[str, np.ndarray], collided: bool, safety_delta: np.ndarray | None = None
) -> dict:
    """/platoon/state: `vectors` holds every STATE_VECTORS and PREDECESSOR_VECTORS field, (N,), NaN where
    undefined; a vehicle whose four predecessor fields are all NaN gets has_predecessor false and 0s."""
    undefined = np.isnan(np.array([vectors[k] for k in PREDECESSOR_VECTORS], dtype=np.float64)).all(axis=0)
    msg = {**head, "t_s": round(float(t_s), 6)}
    for k in STATE_VECTORS:
        msg[k] = _nan_to_none(_floats(vectors[k]))
    msg["has_predecessor"] = (~undefined).tolist()
    for k in PREDECESSOR_VECTORS:
        msg[k] = _nan_to_none(_floats(np.where(undefined, 0.0, vectors[k])))
    msg["collided"] = bool(collided)
    if safety_delta is not None:  # NaN for the leader, who has no predecessor to keep clear of
        msg["safety_delta_mps2"] = _nan_to_none(_floats(np.where(undefined, 0.0, safety_delta)))
    return msg


def delay_message(head: dict, delay_ms: np.ndarray) -> dict:
    """/comm/delay from an (N, N) [sender][receiver] matrix, NaN: nothing held."""
    d = np.round(np.asarray(delay_ms, dtype=np.float64), 3)
    d[np.isnan(d)] = NO_SAMPLE_MS
    return {**head, "rows": [{"delay_ms": col} for col in d.T.tolist()]}


def drop_message(head: dict, dropped: np.ndarray, sinr_db: np.ndarray | None) -> dict:
    """/comm/drop from (N, N) [sender][receiver] matrices; SINR NaN (or inf) where not modelled."""
    lost = np.asarray(dropped, dtype=bool).T.tolist()
    if sinr_db is None:
        return {**head, "rows": [{"dropped": row} for row in lost]}
    s = np.round(np.asarray(sinr_db, dtype=np.float64), 2)
    known = np.isfinite(s)
    s[~known] = 0.0
    rows = zip(lost, s.T.tolist(), known.T.tolist(), strict=True)
    return {**head, "rows": [{"dropped": d, "sinr_db": v, "has_sinr": k} for d, v, k in rows]}


def adjacency_message(head: dict, adjacency: np.ndarray) -> dict:
    """/comm/adjacency from an (N, N) [sender][receiver] {0,1} matrix."""
    adj = np.asarray(adjacency, dtype=np.int64)
    senders, receivers = np.nonzero(adj)
    return {
        **head,
        "rows": [{"adjacency": col} for col in adj.T.tolist()],
        "edges": [{"sender": s, "receiver": r} for s, r in zip(senders.tolist(), receivers.tolist(), strict=True)],
    }


def step_messages(arrays: StepArrays, e: int) -> dict[str, dict]:
    """The four per-step messages of env `e` (writer.encode_step writes the same bytes, faster)."""
    head = {"env": e, "episode": int(arrays.episode[e]), "step": int(arrays.step[e])}
    vectors = {k: getattr(arrays, k)[e] for k in (*STATE_VECTORS, *PREDECESSOR_VECTORS)}
    return {
        "/platoon/state": state_message(
            head, arrays.t_s[e], vectors, arrays.collided[e],
            None if arrays.safety_delta_mps2 is None else arrays.safety_delta_mps2[e],
        ),
        "/comm/delay": delay_message(head, arrays.delay_ms[e]),
        "/comm/drop": drop_message(head, arrays.dropped[e], None if arrays.sinr_db is None else arrays.sinr_db[e]),
        "/comm/adjacency": adjacency_message(head, arrays.adjacency[e]),
    }


def train_update_message(msg: dict) -> dict:
    """/train/update as the learner loop builds it -> v2: statistics a learner lacks (None) are left out."""
    return {k: v for k, v in msg.items() if v is not None}


def _per_cav(values: list) -> dict:
    defined = [v is not None and v == v for v in values]
    return {"value": [v if ok else 0.0 for v, ok in zip(values, defined, strict=True)], "defined": defined}


def episode_message(msg: dict) -> dict:
    """/train/episode as evaluate.episode_summary builds it -> v2: metric lists with None -> value + defined."""
    metrics = msg.get("metrics", {})
    per_cav = {k: v if isinstance(v, dict) else _per_cav(v) for k, v in metrics.items()}
    return {"env_steps": 0, **msg, "metrics": per_cav}


def episode_metrics_lists(msg: dict) -> dict[str, list[float | None]]:
    """The inverse for readers: a v2 /train/episode's metrics as per-CAV lists, None where undefined."""
    return {
        k: [v if ok else None for v, ok in zip(m["value"], m["defined"], strict=True)]
        for k, m in msg.get("metrics", {}).items()
    }
