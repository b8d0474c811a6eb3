"""The method registry: every control method's name, label, recipe section, builder and feature flags.

Everything that lists methods derives from `METHODS`: the recipe's `algo` union, `LEARNING_ALGOS`, the
learner and controller factories (`dct.controllers.factory`), the PettingZoo face and the tests'
parametrisation; `METHOD_LABELS` / `label` are the labels reports print. Adding a method = its implementation file + a config class and a
`Method` entry here.

A learning method's recipe section carries only the fields it uses: SAC's entropy settings are refused
for D3PG, the gate's keys/gumbel_tau for DEC-MARL, the causal prior's settings for methods without one.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from typing import Annotated, Any, Literal, Union

from pydantic import ConfigDict, Discriminator, Field, Tag, field_validator

from dct.core.section import Section


# --------------------------------------------------------------------------- classical controllers
class AccConfig(Section):
    """ACC: u = k_p e_p + k_v (v_{i-1} - v_i) from local (radar) sensing only."""

    name: Literal["acc"]
    kp: float = Field(0.3, description="gain on the spacing error, 1/s^2")
    kv: float = Field(0.8, description="gain on the relative speed, 1/s")


class KalmanConfig(Section):
    """The radar Kalman filter of the degraded modes (dct/controllers/kalman.py): Singer model of the
    predecessor's acceleration, white jerk noise, radar noise on gap and relative speed."""

    jerk_std_mps3: float = Field(2.0, gt=0, le=100, description="process noise: std of the predecessor's jerk, m/s^3")
    maneuver_time_s: float = Field(2.0, gt=0, le=1000, description="Singer time constant of the predecessor's "
                                   "acceleration (its correlation time), s")
    gap_std_m: float = Field(0.1, gt=0, le=100, description="radar noise on the gap, m")
    rel_speed_std_mps: float = Field(0.1, gt=0, le=100, description="radar noise on the relative speed, m/s")


Degraded = Literal["acc", "kalman"]
DEGRADED_ACC, DEGRADED_KALMAN = "acc", "kalman"  # the two modes, by name for the modules that test them
_DEGRADED_DOC = (
    "without fresh V2V data (held sample older than max_age_ms, or none): acc = the ACC fallback law; kalman = "
    "the controller's own law on radar, its predecessor-acceleration feed-forward the Kalman estimate (Ploeg et "
    "al. 2015), the terms that need the leader's data dropped; back to V2V as soon as a fresh sample arrives"
)
# lqr-cacc and dmpc-cacc default to acc: their recipes, studies and yardstick pages were measured with the
# ACC fallback, and this default reproduces every one of them bit for bit
_DEGRADED_ACC_DEFAULT_DOC = (
    _DEGRADED_DOC + "; the default is acc, not kalman as for PATH, Ploeg and DWOC: the yardstick pages "
    "and studies of this method were measured on the ACC fallback and reproduce bit for bit"
)


class PathCaccConfig(Section):
    """PATH CACC (Rajamani): predecessor + leader feed-forward on received data, ACC fallback."""

    name: Literal["path-cacc"]
    c1: float = Field(0.5, ge=0, le=1, description="weight of the leader in the acceleration feed-forward")
    xi: float = Field(1.0, gt=0, le=100, description="damping ratio of the closed loop")
    omega_n: float = Field(1.25, gt=0, le=100, description="closed-loop bandwidth, rad/s (Plexe: 0.2 Hz)")
    max_age_ms: float = Field(300.0, gt=0, description="older received data -> degraded mode, ms")
    fallback: AccConfig = Field(default_factory=lambda: AccConfig(name="acc"))
    degraded: Degraded = Field("kalman", description=_DEGRADED_DOC)
    kalman: KalmanConfig = Field(default_factory=KalmanConfig)


class PloegCaccConfig(Section):
    """Ploeg CACC: u = k_p e + k_d de/dt + feed-forward of the predecessor's acceleration, ACC fallback."""

    name: Literal["ploeg-cacc"]
    kp: float = Field(0.2, description="gain on the spacing error, 1/s^2")
    kd: float = Field(0.7, description="gain on the spacing-error rate, 1/s")
    max_age_ms: float = Field(300.0, gt=0, description="older received data -> degraded mode, ms")
    fallback: AccConfig = Field(default_factory=lambda: AccConfig(name="acc"))
    degraded: Degraded = Field("kalman", description=_DEGRADED_DOC)
    kalman: KalmanConfig = Field(default_factory=KalmanConfig)


class DwocConfig(Section):
    """DWOC: multi-predecessor linear feedback, weights from link quality, states extrapolated over age."""

    name: Literal["dwoc"]
    predecessors: int = Field(3, ge=1, description="how many vehicles ahead (incl. leader if reachable)")
    kp: float = Field(0.2, description="gain on the multi-hop spacing error, 1/s^2")
    kv: float = Field(0.6, description="gain on the multi-hop speed error, 1/s")
    ka: float = Field(0.3, description="feed-forward gain on the predecessors' acceleration")
    age_scale_ms: float = Field(200.0, gt=0, description="weight decays as exp(-age / age_scale)")
    loss_window_steps: int = Field(10, ge=1, description="window of the recent-loss estimate, steps")
    hop_decay: float = Field(0.5, gt=0, le=1, description="prior weight factor per extra hop")
    max_age_ms: float = Field(500.0, gt=0, description="samples older than this get no weight, ms")
    fallback: AccConfig = Field(default_factory=lambda: AccConfig(name="acc"))
    degraded: Degraded = Field("kalman", description=_DEGRADED_DOC)
    kalman: KalmanConfig = Field(default_factory=KalmanConfig)


class DcaccConfig(Section):
    """dCACC (Ploeg et al., IEEE T-ITS 16(1), 2015): the Ploeg CACC law on radar alone, its feed-forward the
    predecessor's acceleration as a Kalman filter estimates it from the radar gap and relative speed."""

    name: Literal["dcacc"]
    kp: float = Field(0.2, description="gain on the spacing error, 1/s^2")
    kd: float = Field(0.7, description="gain on the spacing-error rate, 1/s")
    kalman: KalmanConfig = Field(default_factory=KalmanConfig)


class LqrCaccConfig(Section):
    """lqr-cacc: discrete LQR on [spacing error, relative speed, own accel, predecessor accel], ACC fallback
    or (degraded: kalman) its own gain on the radar Kalman estimate of the predecessor's acceleration."""

    name: Literal["lqr-cacc"]
    q_spacing: float = Field(1.0, gt=0, le=1e6, description="weight of the squared spacing error, 1/m^2")
    q_speed: float = Field(1.0, gt=0, le=1e6, description="weight of the squared relative speed, s^2/m^2")
    q_accel: float = Field(0.0, ge=0, le=1e6, description="weight of the squared own acceleration, s^4/m^2")
    r_input: float = Field(0.03, gt=0, le=1e6, description="lambda, weight of the squared command: the jerk "
                           "trade-off (larger: smoother, looser tracking), s^4/m^2")
    pred_accel_decay: float = Field(0.9, ge=0, lt=1, description="rho per step of the predecessor-acceleration "
                                    "model a' = rho a (how long a received acceleration is expected to last)")
    max_age_ms: float = Field(300.0, gt=0, description="older received data -> degraded mode, ms")
    fallback: AccConfig = Field(default_factory=lambda: AccConfig(name="acc"))
    degraded: Degraded = Field("acc", description=_DEGRADED_ACC_DEFAULT_DOC)
    kalman: KalmanConfig = Field(default_factory=KalmanConfig)


class DmpcCaccConfig(Section):
    """dmpc-cacc: per-CAV receding-horizon QP on the predecessor's broadcast plan (OSQP), ACC fallback or
    (degraded: kalman) its QP on the predecessor extrapolated from radar and the Kalman estimate."""

    name: Literal["dmpc-cacc"]
    horizon_steps: int = Field(20, ge=1, le=200, description="prediction horizon, steps of dt_s")
    q_spacing: float = Field(1.0, gt=0, le=1e6, description="weight of the squared predicted spacing error, 1/m^2")
    q_speed: float = Field(1.0, gt=0, le=1e6, description="weight of the squared predicted relative speed, s^2/m^2")
    r_input: float = Field(0.03, gt=0, le=1e6, description="weight of the squared command, s^4/m^2")
    r_delta: float = Field(0.0, ge=0, le=1e6, description="weight of the squared command change per step, s^4/m^2")
    min_gap_m: float = Field(1.0, ge=0, le=1000, description="hard lower bound on every predicted gap, m")
    pred_accel_decay: float = Field(0.9, ge=0, lt=1, description="rho of the acceleration extrapolation where "
                                    "no plan was received (the leader, lost plans): a' = rho a per step")
    max_age_ms: float = Field(300.0, gt=0, description="older received data -> degraded mode, ms")
    solver: Literal["osqp"] = Field("osqp", description="QP solver (OSQP, pip package osqp)")
    fallback: AccConfig = Field(default_factory=lambda: AccConfig(name="acc"))
    degraded: Degraded = Field("acc", description=_DEGRADED_ACC_DEFAULT_DOC)
    kalman: KalmanConfig = Field(default_factory=KalmanConfig)


class OracleLqrConfig(Section):
    """oracle-lqr: causal centralised LQR with perfect information (a reference, not deployable)."""

    name: Literal["oracle-lqr"]
    r_input: float = Field(0.01, gt=0, le=1e6, description="weight of each squared command, s^4/m^2")
    leader_accel_decay: float = Field(0.9, ge=0, lt=1, description="rho of the leader-acceleration model a' = rho a")


class OraclePreviewConfig(Section):
    """oracle-preview: the perfect-preview centralised optimum, one QP per episode (a lower bound)."""

    name: Literal["oracle-preview"]
    min_gap_m: float = Field(0.1, ge=0, le=1000, description="lower bound on every gap of the plan, m")
    tolerance: float = Field(1e-7, gt=0, le=1e-2, description="OSQP's absolute and relative tolerance")
    max_iter: int = Field(200000, ge=100, le=10_000_000, description="OSQP iteration limit per episode")


# --------------------------------------------------------------------------- learners: shared field groups
BaseControllerConfig = Annotated[
    Union[AccConfig, PathCaccConfig, PloegCaccConfig, DwocConfig, LqrCaccConfig], Field(discriminator="name")  # noqa: UP007
]


class ResidualConfig(Section):
    """dct's residual policy: the learner adds a bounded correction to a classical controller's command."""

    base: BaseControllerConfig = Field(..., description="the classical controller the policy corrects "
                                       "(acc, path-cacc, ploeg-cacc, dwoc or lqr-cacc, with its gains)")
    range_mps2: float = Field(1.0, gt=0, le=6, description="the policy's correction lies in ±range, m/s^2")


class LearnerConfig(Section):
    """Network settings every learning method has (docs/model-choices.md, Methods)."""

    hidden: int = Field(128, ge=8, le=4096, description="hidden units per layer")
    share_actor: bool = Field(True, description="one actor for all agents with an agent-id input")
    max_neighbours: int = Field(5, ge=1, description="candidate neighbours considered per agent")
    own_speed: bool = Field(
        True, description="the policy sees its own speed (the paper's state); false: every input is relative "
        "to the vehicle (spacing and speed errors, accelerations, ages), so it acts alike at 5 and 30 m/s"
    )
    extrapolate_held: bool = Field(
        False, description="each held V2V sample is predicted over its age to the current instant (constant "
        "acceleration, as DWOC does) before its errors are formed; false: the paper's stale sample beside its age"
    )
    residual: ResidualConfig | None = Field(
        None, description="dct: command = base controller's + the policy's correction in ±range_mps2, the base "
        "command also an input of the policy (README, Learning); null: the paper, the policy commands u itself"
    )


class _Keys(Section):
    keys: int = Field(2, ge=1, description="m: number of keys (partners) of the gate")


class _Gumbel(Section):
    gumbel_tau: float = Field(1.0, gt=0, description="Gumbel-softmax temperature of the learned gate")


class _Sac(Section):
    init_alpha: float = Field(0.2, gt=0, description="initial entropy coefficient")
    target_entropy_scale: float = Field(1.0, description="target entropy = -scale * action dim")


class _CausalPrior(Section):
    causal_temperature: float = Field(1.0, gt=0, description="lambda of the Boltzmann distributions (eq. 23)")
    causal_grid: int = Field(11, ge=3, description="grid of u_i values for the causal KL")
    causal_samples: int = Field(8, ge=2, description="samples of pi_j for the marginal (eq. 24)")
    causal_percentile: float = Field(60.0, ge=0, le=100, description="delta: label 1 above this KL percentile")
    prior_every_updates: int = Field(10, ge=1, description="train the prior net every this many updates")


class DctMarlConfig(_CausalPrior, _Sac, _Gumbel, _Keys, LearnerConfig):
    """DCT-MARL (paper sec. IV): delay-augmented state, multi-key gate + causal prior network."""

    name: Literal["dct-marl"]
    gate_fixes: bool = Field(
        False, description="dct's gate (README, Learning): every key may choose silence, the untrained prior "
        "score of the leader is replaced by the neutral 0.5, the topology entropy H(rho) enters the actor "
        "objective (eq. 8-9), log-probabilities in normalised action units; false: the original gate"
    )


class DecMarlConfig(_Sac, LearnerConfig):
    """DEC-MARL: delay-augmented state, fixed leader + predecessor topology, no gate."""

    name: Literal["dec-marl"]


class LebMarlConfig(_CausalPrior, _Sac, _Keys, LearnerConfig):
    """LEB-MARL (I2C): causal prior gate, no delay or link-quality features."""

    name: Literal["leb-marl"]
    prior_threshold: float = Field(0.5, ge=0, le=1, description="prior score above which j is a partner")


class D3pgConfig(_Gumbel, _Keys, LearnerConfig):
    """D3PG: independent DDPG learners with an acceleration head and a discrete topology head."""

    name: Literal["d3pg"]
    exploration_std: float = Field(0.3, ge=0, description="Gaussian exploration noise on u, m/s^2")


# --------------------------------------------------------------------------- the registry
Gate = Literal["none", "keys", "fixed", "prior"]


# what a method drives on (`senses`): the sensors column of every table that lists methods
RADAR_AND_V2V = "radar + V2V"
V2V_ONLY = "V2V only (paper-faithful)"  # no radar: blind when the radio dies
V2V_RADAR_BASE = "V2V + base's radar"  # a residual policy: its base controller reads the radar


@dataclass(frozen=True)
class Method:
    """One control method. `builder` is "module:attribute", imported on use (torch only for learners).

    Classical builders take (algo config, platoon config); learning builders take (recipe, n_envs).
    """

    name: str
    label: str  # as figures and tables print it
    config: type[Section]
    learns: bool
    builder: str
    with_delay: bool = False  # eq. 17 augmentation: u_{t-1}, age ξ, availability flag
    gate: Gate = "none"  # keys: learned multi-key gate; fixed: leader + predecessor; prior: I2C threshold
    uses_prior: bool = False  # a prior net trained on causal labels (eq. 13, 22-24)
    deterministic: bool = False  # deterministic policy (DDPG head, no entropy coefficient)
    # the paper's tables ("II", "III") that report this method; Table II's comparison also takes every
    # classical controller that is not a yardstick, as an anchor the paper did not run
    paper_table: tuple[str, ...] = ()
    proposed: bool = False  # the paper's proposed method: the one the report's verdicts, heatmap and fair table are about
    # a reference every result stands beside (lqr-cacc, dmpc-cacc, the oracles): shown with every table,
    # never ranked as one of the paper's anchors
    yardstick: bool = False
    oracle: bool = False  # privileged information (true state of every vehicle, or the leader's future): not deployable
    bound: bool = False  # the lower bound every table's "gap to bound" is measured against
    senses: str = RADAR_AND_V2V  # what it drives on, for the tables' sensors column (learners: per recipe, `senses`)
    # beside every result (`dct eval`'s tables, `dct train`'s end-of-training panel), on the same episodes:
    # "tuned" (with the gains of the shipped `dct tune` result of the result's setting, dct/data/tuned/),
    # "default" (at its defaults, as `dct yardsticks` runs it), "" not shown
    beside_result: Literal["", "tuned", "default"] = ""

    def build(self):
        """The implementing class (or factory function)."""
        module, attr = self.builder.split(":")
        return getattr(importlib.import_module(module), attr)


_ENTRIES = (
    Method("dct-marl", "DCT-MARL", DctMarlConfig, True, "dct.agents.dct_marl:DctMarl",
           with_delay=True, gate="keys", uses_prior=True, paper_table=("II", "III"), proposed=True),
    Method("dec-marl", "DEC-MARL", DecMarlConfig, True, "dct.agents.dec_marl:DecMarl",
           with_delay=True, gate="fixed", paper_table=("III",)),
    Method("leb-marl", "LEB-MARL", LebMarlConfig, True, "dct.agents.leb_marl:LebMarl",
           with_delay=False, gate="prior", uses_prior=True, paper_table=("III",)),
    Method("d3pg", "D3PG", D3pgConfig, True, "dct.agents.d3pg:D3pg",
           with_delay=True, gate="keys", deterministic=True, paper_table=("II",)),
    Method("dwoc", "DWOC", DwocConfig, False, "dct.controllers.dwoc:Dwoc", paper_table=("II",)),
    Method("acc", "ACC", AccConfig, False, "dct.controllers.acc:Acc", senses="radar"),
    Method("path-cacc", "PATH CACC", PathCaccConfig, False, "dct.controllers.cacc:PathCacc", beside_result="tuned"),
    Method("ploeg-cacc", "Ploeg CACC", PloegCaccConfig, False, "dct.controllers.cacc:PloegCacc"),
    Method("dcacc", "dCACC", DcaccConfig, False, "dct.controllers.dcacc:Dcacc", senses="radar"),
    Method("lqr-cacc", "LQR-CACC", LqrCaccConfig, False, "dct.controllers.lqr:LqrCacc", yardstick=True,
           beside_result="default"),
    Method("dmpc-cacc", "DMPC-CACC", DmpcCaccConfig, False, "dct.controllers.dmpc:DmpcCacc", yardstick=True),
    Method("oracle-lqr", "oracle: centralised LQR", OracleLqrConfig, False, "dct.controllers.lqr:OracleLqr",
           yardstick=True, oracle=True, senses="every vehicle's true state now"),
    Method("oracle-preview", "oracle: preview bound", OraclePreviewConfig, False,
           "dct.controllers.preview:PreviewOptimum", yardstick=True, oracle=True, bound=True,
           senses="the leader's whole future, every vehicle's state"),
)  # fmt: skip
METHODS: dict[str, Method] = {m.name: m for m in _ENTRIES}
METHOD_NAMES: tuple[str, ...] = tuple(METHODS)  # report order: learners first
LEARNING_ALGOS: tuple[str, ...] = tuple(m.name for m in _ENTRIES if m.learns)
YARDSTICKS: tuple[str, ...] = tuple(m.name for m in _ENTRIES if m.yardstick)
BOUND: str = next(m.name for m in _ENTRIES if m.bound)  # the perfect-preview optimum
DEGRADABLE_ALGOS: tuple[str, ...] = tuple(m.name for m in _ENTRIES if "degraded" in m.config.model_fields)
ORACLES: tuple[str, ...] = tuple(m.name for m in _ENTRIES if m.oracle)
CLASSICAL_ALGOS: tuple[str, ...] = tuple(m.name for m in _ENTRIES if not m.learns)
METHOD_LABELS: dict[str, str] = {m.name: m.label for m in _ENTRIES}
# (method, "tuned" / "default") of the methods every result stands beside (dct.loops.yardsticks.beside_result)
BESIDE_RESULT: tuple[tuple[str, str], ...] = tuple((m.name, m.beside_result) for m in _ENTRIES if m.beside_result)

# --------------------------------------------------------------------------- plugins (outside controllers)
PLUGIN_GROUP = "dct.methods"  # the entry-point group a package registers its controllers in
# `package.module:Class` (nested classes allowed after the colon)
PLUGIN_PATH = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


def plugin_entry_points() -> dict[str, Any]:
    """The installed `dct.methods` entry points by name (read on every call: a test or a fresh install
    adds distributions to sys.path at run time)."""
    return {ep.name: ep for ep in importlib_metadata.entry_points(group=PLUGIN_GROUP)}


def is_plugin(name: str) -> bool:
    """Whether an algo name is an outside controller (not a registry method)."""
    return name not in METHODS


class PluginConfig(Section):
    """An outside controller: `name` is `module:Class` or a `dct.methods` entry-point name; every other key
    of the section is the plugin's own setting, validated by the class (its `Config` model, or its
    constructor) when the controller is built (dct/controllers/plugin.py)."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)

    # `not` keeps the JSON Schema's oneOf exclusive: a registry name is never read as a plugin
    name: str = Field(..., description=f"module:Class, or a name registered in the {PLUGIN_GROUP} entry-point group",
                      json_schema_extra={"not": {"enum": list(METHODS)}})

    @field_validator("name")
    @classmethod
    def _resolvable(cls, name: str) -> str:
        if PLUGIN_PATH.match(name) or name in plugin_entry_points():
            return name
        raise ValueError(f"{name!r} is not a method ({', '.join(METHODS)}), a module:Class path or a "
                         f"{PLUGIN_GROUP} entry point")

    @property
    def settings(self) -> dict[str, Any]:
        """The plugin's own keys (the section without `name`)."""
        return dict(self.model_extra or {})


def _algo_tag(section: Any) -> str | None:
    name = section.get("name") if isinstance(section, dict) else getattr(section, "name", None)
    if not isinstance(name, str):
        return None
    return PLUGIN_TAG if is_plugin(name) else name


PLUGIN_TAG = "plugin"  # the tag of PluginConfig in AlgoConfig (validation errors leave it out of the field path)
# the recipe's `algo` section: one of the registry's config classes, told apart by `name`, or a plugin
AlgoConfig = Annotated[
    Union[tuple(Annotated[m.config, Tag(m.name)] for m in _ENTRIES) + (Annotated[PluginConfig, Tag(PLUGIN_TAG)],)],  # noqa: UP007
    Discriminator(_algo_tag, custom_error_type="missing_name",
                  custom_error_message="needs a name: a method (`dct methods`), module:Class or a "
                  f"{PLUGIN_GROUP} entry point"),
]


def method(name: str) -> Method:
    """The registry entry of `name`; a RecipeError lists the known methods."""
    from dct.core.errors import RecipeError

    if name not in METHODS:
        if name in plugin_entry_points() or PLUGIN_PATH.match(name):
            raise RecipeError(f"algo.name: {name!r} is a plugin controller: it has no registry entry (it does "
                              "not learn, and takes no part in the paper's tables)")
        raise RecipeError(f"algo.name: {name!r} is not a method ({', '.join(METHODS)})")
    return METHODS[name]


def label(name: str) -> str:
    """The printed label of a method (the name itself for an unknown one)."""
    return METHODS[name].label if name in METHODS else name


def senses(name: str, radar: bool = False, residual: bool = False) -> str:
    """What a method drives on, for every table's sensors column: a classical or oracle method's own
    (`Method.senses`); a learner's from its recipe: radar + V2V with platoon.radar, else V2V only (the
    paper's learners, blind when the radio dies) or, for a residual policy, V2V plus the radar its base
    controller reads (the base, not the network, sees the gap)."""
    m = METHODS.get(name)
    if m is None:
        return "its plugin's own"
    if not m.learns:
        return m.senses
    return RADAR_AND_V2V if radar else V2V_RADAR_BASE if residual else V2V_ONLY


def is_proposed(name: str) -> bool:
    """Whether `name` is the paper's proposed method (False for an unknown name)."""
    return name in METHODS and METHODS[name].proposed


def proposed_method() -> Method:
    """The registry entry of the paper's proposed method (the one entry flagged `proposed`)."""
    return next(m for m in METHODS.values() if m.proposed)


def table_methods(table: str) -> tuple[str, ...]:
    """The methods the report compares in the paper's table `table` ("II", "III"), in registry order:
    those the paper's table reports, and for Table II every classical non-yardstick controller too."""
    return tuple(m.name for m in METHODS.values()
                 if table in m.paper_table or (table == "II" and not m.learns and not m.yardstick))


# The paper's reported numbers per CAV (Tables II and III): string stability S_i and driving comfort G_i,
# in the paper's row order (its baselines, then DCT-MARL).
PAPER_S: dict[str, tuple[float, ...]] = {
    "dwoc": (0.109, 0.177, 0.266, 0.295, 0.312), "d3pg": (0.097, 0.141, 0.154, 0.258, 0.221),
    "dec-marl": (0.114, 0.138, 0.167, 0.248, 0.279), "leb-marl": (0.103, 0.125, 0.134, 0.197, 0.221),
    "dct-marl": (0.086, 0.097, 0.088, 0.112, 0.103),
}  # fmt: skip
PAPER_G: dict[str, tuple[float, ...]] = {
    "dwoc": (0.512, 0.404, 0.358, 0.329, 0.302), "d3pg": (0.643, 0.616, 0.592, 0.571, 0.548),
    "dec-marl": (0.681, 0.628, 0.538, 0.516, 0.505), "leb-marl": (0.739, 0.712, 0.6358, 0.673, 0.629),
    "dct-marl": (0.827, 0.816, 0.797, 0.771, 0.775),
}  # fmt: skip
