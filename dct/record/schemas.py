"""MCAP topic names, pydantic message models (-> JSON Schemas `dct.*`) and the step arrays they carry."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

# Matrices are indexed [sender][receiver] over all N vehicles (0 = leader).


class _Msg(BaseModel):
    model_config = ConfigDict(extra="forbid")

    env: int = Field(..., ge=0, description="index in the vector env")
    episode: int = Field(..., ge=0, description="episode counter of this env")
    step: int = Field(..., ge=0, description="step within the episode")


class PlatoonState(_Msg):
    """True state of every vehicle after an env step (leader = index 0)."""

    t_s: float
    position_m: list[float]
    speed_mps: list[float]
    accel_mps2: list[float]
    command_mps2: list[float]
    gap_m: list[float | None] = Field(..., description="bumper-to-bumper gap to the predecessor (leader null)")
    spacing_error_m: list[float | None]
    speed_error_mps: list[float | None]
    reward: list[float | None]
    collided: bool = Field(False, description="a collision happened in this step")
    safety_delta_mps2: list[float | None] | None = Field(
        None, description="safety layer: filtered minus requested command (<= 0; leader null); absent when off"
    )


class CommDelay(_Msg):
    """delay_ms[s][r]: age of the newest sample receiver r holds from sender s (null: none)."""

    delay_ms: list[list[float | None]]


class CommDrop(_Msg):
    """dropped[s][r]: the packet sent this step from s to r was lost; sinr_db where modelled."""

    dropped: list[list[bool]]
    sinr_db: list[list[float | None]] | None = None


class Adjacency(_Msg):
    """adjacency[s][r] in {0,1}: receiver r used sender s's information this step."""

    adjacency: list[list[int]]
    edges: list[list[int]] = Field(..., description="flat list of [sender, receiver] pairs")


class TrainUpdate(BaseModel):
    """One gradient update (or a logged summary of a few)."""

    model_config = ConfigDict(extra="forbid")
    env_steps: int
    update: int
    losses: dict[str, float]
    alpha: float | None = None
    prior_accuracy: float | None = None
    grad_norms: dict[str, float] = Field(default_factory=dict)


class EpisodeSummary(_Msg):
    """End of one episode of one env: returns per agent, metrics, collisions."""

    profile: str
    seed: int
    length_steps: int
    terminated: bool = Field(..., description="ended by a collision (not by the step limit)")
    returns: list[float] = Field(..., description="undiscounted return per agent (CAV1..)")
    collisions: int
    metrics: dict[str, list[float | None]] = Field(default_factory=dict)
    env_steps: int = Field(0, description="training env steps so far (0 for evaluation)")


TOPICS: dict[str, type[BaseModel]] = {
    "/platoon/state": PlatoonState,
    "/comm/delay": CommDelay,
    "/comm/drop": CommDrop,
    "/comm/adjacency": Adjacency,
    "/train/update": TrainUpdate,
    "/train/episode": EpisodeSummary,
}
STEP_TOPICS = ("/platoon/state", "/comm/delay", "/comm/drop", "/comm/adjacency")


def schema_name(model: type[BaseModel]) -> str:
    return f"dct.{model.__name__}"


def json_schemas() -> dict[str, dict]:
    """topic -> JSON Schema of its messages."""
    return {topic: model.model_json_schema() for topic, model in TOPICS.items()}


@dataclass(frozen=True)
class StepArrays:
    """Everything one vector-env step logs, as stacked arrays (E envs, N vehicles)."""

    episode: np.ndarray  # (E,) int
    step: np.ndarray  # (E,) int, step index within the episode after this step
    t_s: np.ndarray  # (E,)
    position_m: np.ndarray  # (E, N)
    speed_mps: np.ndarray  # (E, N)
    accel_mps2: np.ndarray  # (E, N)
    command_mps2: np.ndarray  # (E, N) (leader: its own profile acceleration)
    gap_m: np.ndarray  # (E, N) nan for the leader
    spacing_error_m: np.ndarray  # (E, N) nan for the leader
    speed_error_mps: np.ndarray  # (E, N) nan for the leader
    reward: np.ndarray  # (E, N) nan for the leader
    collided: np.ndarray  # (E,) bool
    delay_ms: np.ndarray  # (E, N, N) nan: nothing held
    dropped: np.ndarray  # (E, N, N) bool
    adjacency: np.ndarray  # (E, N, N) {0,1}
    sinr_db: np.ndarray | None = None  # (E, N, N) nan where not modelled
    active: np.ndarray | None = None  # (E,) bool: which envs to log (None: all)
    safety_delta_mps2: np.ndarray | None = None  # (E, N) safety layer's change of u, nan leader; None: off


def _nullable(a: np.ndarray, ndigits: int = 6) -> list:
    """A float array -> nested lists with NaN as None, rounded to keep logs small."""
    rounded = np.round(a.astype(np.float64), ndigits)
    obj = rounded.astype(object)
    obj[np.isnan(rounded)] = None
    return obj.tolist()


def step_messages(arrays: StepArrays, e: int) -> dict[str, dict]:
    """The four per-step messages of env `e` as plain dicts (validated by the JSON Schemas in tests)."""
    head = {"env": e, "episode": int(arrays.episode[e]), "step": int(arrays.step[e])}
    adj = arrays.adjacency[e].astype(np.int64)
    senders, receivers = np.nonzero(adj)
    drop = {**head, "dropped": arrays.dropped[e].astype(bool).tolist()}
    if arrays.sinr_db is not None:
        drop["sinr_db"] = _nullable(arrays.sinr_db[e], 2)
    return {
        "/platoon/state": {
            **head,
            "t_s": round(float(arrays.t_s[e]), 6),
            "position_m": _nullable(arrays.position_m[e]),
            "speed_mps": _nullable(arrays.speed_mps[e]),
            "accel_mps2": _nullable(arrays.accel_mps2[e]),
            "command_mps2": _nullable(arrays.command_mps2[e]),
            "gap_m": _nullable(arrays.gap_m[e]),
            "spacing_error_m": _nullable(arrays.spacing_error_m[e]),
            "speed_error_mps": _nullable(arrays.speed_error_mps[e]),
            "reward": _nullable(arrays.reward[e]),
            "collided": bool(arrays.collided[e]),
            **(
                {} if arrays.safety_delta_mps2 is None
                else {"safety_delta_mps2": _nullable(arrays.safety_delta_mps2[e])}
            ),
        },
        "/comm/delay": {**head, "delay_ms": _nullable(arrays.delay_ms[e], 3)},
        "/comm/drop": drop,
        "/comm/adjacency": {
            **head,
            "adjacency": adj.tolist(),
            "edges": np.stack([senders, receivers], axis=1).tolist(),
        },
    }
