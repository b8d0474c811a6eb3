"""EpisodeTraces and metrics -> tidy column dicts: one row per (env, episode, step, vehicle) or (episode, CAV).

Both tables lead with the same identity columns, `run_id, method, split, env, episode`, so tables of
many runs concatenate and group by method and split; a vehicle is `cav` in both (its index in the
platoon: 0 the leader, 1.. the CAVs), and a sender's columns end in `_from_<s>` with the same index.
"""

from __future__ import annotations

import numpy as np

from dct.analysis.episodes import EpisodeTrace
from dct.analysis.metrics import METRICS

STATE_FIELDS = ("position_m", "speed_mps", "accel_mps2", "command_mps2",
                "gap_m", "spacing_error_m", "speed_error_mps", "reward")  # fmt: skip


def _identity(rows: int, run_id: str, method: str, split: str) -> dict[str, np.ndarray]:
    return {
        "run_id": np.full(rows, run_id, dtype=object),
        "method": np.full(rows, method, dtype=object),
        "split": np.full(rows, split, dtype=object),
    }


def step_columns(trace: EpisodeTrace, run_id: str = "", method: str = "", split: str = "") -> dict[str, np.ndarray]:
    """One row per (step, vehicle) of one episode, vehicle-major within a step.

    The vehicle of a row (`cav`, 0 = leader) is also the receiver of its comm columns:
    delay_ms_from_s is the age of the newest sample it held from sender s (NaN: nothing held or not
    logged), dropped_from_s whether s's packet to it was lost, used_from_s whether its decision used s
    (adjacency). Leader rows have NaN gap/errors/reward (it has no predecessor). Runs with the safety
    layer on add safety_delta_mps2. `method` is the registry name, `split` the episode's (train/test).
    """
    t, n = trace.n_steps, trace.n_vehicles
    rows = t * n
    cols: dict[str, np.ndarray] = {
        **_identity(rows, run_id, method, split),
        "env": np.full(rows, trace.env, dtype=np.int64),
        "episode": np.full(rows, trace.episode, dtype=np.int64),
        "profile": np.full(rows, trace.profile or "", dtype=object),
        "seed": np.full(rows, -1 if trace.seed is None else trace.seed, dtype=np.int64),
        "step": np.repeat(trace.step.astype(np.int64), n),
        "t_s": np.repeat(trace.t_s, n),
        "cav": np.tile(np.arange(n, dtype=np.int64), t),
        "is_leader": np.tile(np.arange(n) == 0, t),
    }
    for name in STATE_FIELDS:
        cols[name] = getattr(trace, name).reshape(rows).astype(np.float64)
    if trace.safety_delta_mps2 is not None:  # runs with the safety layer on: its change of the command
        cols["safety_delta_mps2"] = trace.safety_delta_mps2.reshape(rows).astype(np.float64)
    cols["collided"] = np.repeat(trace.collided.astype(bool), n)
    # [t, sender, receiver] -> rows (t, receiver), one column per sender
    delay = trace.delay_ms.transpose(0, 2, 1).reshape(rows, n).astype(np.float64)
    dropped = trace.dropped.transpose(0, 2, 1).reshape(rows, n)
    used = trace.adjacency.transpose(0, 2, 1).reshape(rows, n).astype(bool)
    for s in range(n):
        cols[f"delay_ms_from_{s}"] = delay[:, s]
    for s in range(n):
        cols[f"dropped_from_{s}"] = dropped[:, s]
    for s in range(n):
        cols[f"used_from_{s}"] = used[:, s]
    return cols


def episode_columns(per_episode: list[dict], run_id: str = "", method: str = "") -> dict[str, np.ndarray]:
    """One row per (episode, CAV) from run_metrics()["per_episode"]: every METRICS entry as a column
    (NaN where undefined, e.g. an infinite time-to-collision); `cav` 1.. as in the steps table."""
    cols: dict[str, list] = {k: [] for k in ("run_id", "method", "split", "env", "episode", "profile", "seed", "cav",
                                             "length_steps", "collided")}
    names = list(METRICS)
    for k in names:
        cols[k] = []
    for ep in per_episode:
        n_cavs = max((len(v) for v in ep["metrics"].values()), default=0)
        for i in range(n_cavs):
            cols["run_id"].append(run_id)
            cols["method"].append(method)
            cols["split"].append(ep.get("split") or "")
            cols["env"].append(ep["env"])
            cols["episode"].append(ep["episode"])
            cols["profile"].append(ep.get("profile") or "")
            cols["seed"].append(-1 if ep.get("seed") is None else ep["seed"])
            cols["cav"].append(i + 1)
            cols["length_steps"].append(ep["length_steps"])
            cols["collided"].append(bool(ep["collided"]))
            for k in names:
                values = ep["metrics"].get(k) or []
                v = values[i] if i < len(values) else None
                cols[k].append(np.nan if v is None else v)
    types = {"run_id": object, "method": object, "split": object, "profile": object, "collided": bool,
             **{k: np.float64 for k in names}}
    return {k: np.asarray(v, dtype=types.get(k, np.int64)) for k, v in cols.items()}
