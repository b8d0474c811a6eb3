"""MCAP topic names, their JSON Schemas (`dct.v2.*`, shaped for Foxglove's message paths) and the step arrays they carry."""

from __future__ import annotations

from dct.core.step_arrays import StepArrays  # noqa: F401 - the arrays the step topics carry

# Wire layout v2 (the Foxglove rules: one primitive type per array item, objects with properties, no
# nested arrays, no null items):
# - per-vehicle arrays are indexed by vehicle (0 = leader): /platoon/state.speed_mps[3] is CAV3;
# - matrices are arrays of per-RECEIVER rows, each indexed by SENDER: /comm/delay.rows[2].delay_ms[0] is
#   the age of the newest leader sample CAV2 holds (in memory they stay [sender][receiver] arrays);
# - nulls became masks or sentinels: has_predecessor (false: gap/errors/reward are 0 placeholders),
#   delay_ms -1 (nothing held), has_sinr (false: sinr_db is a 0 placeholder).
SCHEMA_VERSION = 2
SCHEMA_PREFIX = f"dct.v{SCHEMA_VERSION}."
NO_SAMPLE_MS = -1.0  # /comm/delay sentinel: the receiver holds no sample of that sender
STATE_VECTORS = ("position_m", "speed_mps", "accel_mps2", "command_mps2")
PREDECESSOR_VECTORS = ("gap_m", "spacing_error_m", "speed_error_mps", "reward")  # undefined for the leader
LOSS_NAMES = ("actor", "critic", "alpha_loss", "entropy", "prior", "selected_partners")
GRAD_NETS = ("actor", "critic", "prior")
# the per-CAV metrics an EpisodeSummary may carry, in schema order: the wire contract names them here, below
# the analysis that computes each (dct.analysis.metrics.METRICS is keyed by exactly these, in this order)
EPISODE_METRICS = (
    "string_stability", "comfort", "rms_spacing_error_m", "max_abs_spacing_error_m", "min_gap_m", "min_ttc_s",
    "collisions", "rms_jerk_mps3", "l2_gain", "episode_return", "safety_intervention_rate", "safety_mean_delta_mps2",
)


def _t(kind: str, description: str = "") -> dict:
    return {"type": kind, **({"description": description} if description else {})}


def _array(item: dict, description: str = "") -> dict:
    return {"type": "array", "items": item, **({"description": description} if description else {})}


def _object(properties: dict, description: str = "", optional: tuple[str, ...] = ()) -> dict:
    return {
        "type": "object",
        **({"description": description} if description else {}),
        "properties": properties,
        "required": [k for k in properties if k not in optional],
        "additionalProperties": False,
    }


_HEAD = {
    "env": _t("integer", "index in the vector env"),
    "episode": _t("integer", "episode counter of this env"),
    "step": _t("integer", "step within the episode"),
}
_PER_VEHICLE = "per vehicle, 0 = leader"


def _platoon_state() -> dict:
    return _object(
        {
            **_HEAD,
            "t_s": _t("number", "simulation time of the episode"),
            **{k: _array(_t("number"), _PER_VEHICLE) for k in STATE_VECTORS},
            "has_predecessor": _array(
                _t("boolean"), "false (the leader): gap_m, spacing_error_m, speed_error_mps, reward hold 0"
            ),
            "gap_m": _array(_t("number"), "bumper-to-bumper gap to the predecessor, " + _PER_VEHICLE),
            "spacing_error_m": _array(_t("number"), _PER_VEHICLE),
            "speed_error_mps": _array(_t("number"), _PER_VEHICLE),
            "reward": _array(_t("number"), _PER_VEHICLE),
            "collided": _t("boolean", "a collision happened in this step"),
            "safety_delta_mps2": _array(
                _t("number"),
                "safety layer: filtered minus requested command (<= 0; leader 0), " + _PER_VEHICLE
                + "; absent when the layer is off",
            ),
        },
        "True state of every vehicle after an env step (leader = index 0).",
        optional=("safety_delta_mps2",),
    )


def _rows(item: dict, description: str, optional: tuple[str, ...] = ()) -> dict:
    return _array(_object(item, optional=optional), "one row per receiver (0 = leader); " + description)


def _comm_delay() -> dict:
    return _object(
        {
            **_HEAD,
            "rows": _rows(
                {"delay_ms": _array(_t("number"), "per sender; -1: nothing held")},
                "rows[r].delay_ms[s]: age of the newest sample receiver r holds from sender s",
            ),
        },
        "Information age of every (sender, receiver) pair behind this step's decision.",
    )


def _comm_drop() -> dict:
    return _object(
        {
            **_HEAD,
            "rows": _rows(
                {
                    "dropped": _array(_t("boolean"), "per sender: the packet from s to r was lost"),
                    "sinr_db": _array(_t("number"), "per sender, where modelled (0 where has_sinr is false)"),
                    "has_sinr": _array(_t("boolean"), "per sender"),
                },
                "the broadcast behind this step's decision",
                optional=("sinr_db", "has_sinr"),
            ),
        },
        "Which packets of the broadcast behind this step's decision were lost; SINR where modelled.",
    )


def _adjacency() -> dict:
    return _object(
        {
            **_HEAD,
            "rows": _rows(
                {"adjacency": _array(_t("integer"), "per sender: 1 if receiver r used sender s this step")},
                "the information topology of this step",
            ),
            "edges": _array(
                _object({"sender": _t("integer"), "receiver": _t("integer")}), "the 1s of rows, sender-major"
            ),
        },
        "Which senders each receiver actually used for its decision.",
    )


def _train_update() -> dict:
    return _object(
        {
            "env_steps": _t("integer"),
            "update": _t("integer"),
            "losses": _object({k: _t("number") for k in LOSS_NAMES}, optional=LOSS_NAMES),
            "alpha": _t("number", "entropy coefficient (absent for learners without one)"),
            "prior_accuracy": _t("number", "prior-net accuracy (absent for learners without one)"),
            "grad_norms": _object({k: _t("number") for k in GRAD_NETS}, optional=GRAD_NETS),
            "env_steps_per_s": _t("number", "training throughput since the previous /train/update, env steps per "
                                  "wall-clock second (absent in logs written before it was recorded)"),
        },
        "Mean statistics of a few gradient updates.",
        optional=("alpha", "prior_accuracy", "env_steps_per_s"),
    )


def _episode_summary() -> dict:
    per_cav = _object(
        {"value": _array(_t("number"), "per CAV (CAV1..); 0 where undefined"), "defined": _array(_t("boolean"))}
    )
    return _object(
        {
            **_HEAD,
            "profile": _t("string"),
            "seed": _t("integer"),
            "length_steps": _t("integer"),
            "terminated": _t("boolean", "ended by a collision (not by the step limit)"),
            "returns": _array(_t("number"), "undiscounted return per agent (CAV1..)"),
            "collisions": _t("integer"),
            "metrics": _object({k: per_cav for k in EPISODE_METRICS}, optional=EPISODE_METRICS),
            "env_steps": _t("integer", "training env steps so far (0 for evaluation)"),
        },
        "End of one episode of one env: returns per agent, metrics, collisions.",
    )


# topic -> (schema name without prefix, schema builder)
_DCT_TOPICS = {
    "/platoon/state": ("PlatoonState", _platoon_state),
    "/comm/delay": ("CommDelay", _comm_delay),
    "/comm/drop": ("CommDrop", _comm_drop),
    "/comm/adjacency": ("Adjacency", _adjacency),
    "/train/update": ("TrainUpdate", _train_update),
    "/train/episode": ("EpisodeSummary", _episode_summary),
}
TOPICS = tuple(_DCT_TOPICS)
STEP_TOPICS = ("/platoon/state", "/comm/delay", "/comm/drop", "/comm/adjacency")


def schema_name(topic: str) -> str:
    """The v2 schema name of one of dct's own topics, e.g. dct.v2.PlatoonState."""
    return SCHEMA_PREFIX + _DCT_TOPICS[topic][0]


def json_schemas() -> dict[str, dict]:
    """topic -> JSON Schema of its messages (dct's own topics)."""
    return {topic: build() for topic, (_, build) in _DCT_TOPICS.items()}
