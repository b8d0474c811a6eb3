"""Pydantic models of a recipe (one YAML file = one experiment) and its strict loader with overrides."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import Field, ValidationError, model_validator

from dct.core.errors import RecipeError
from dct.core.safeload import MAX_YAML_CHARS, load_yaml
from dct.core.section import BOOL_NUMBER
from dct.core.section import Section as _Section
from dct.core.textfile import read_text
from dct.methods import (  # noqa: F401 - the algo sections are part of a recipe's public names
    DEGRADABLE_ALGOS,
    DEGRADED_ACC,
    LEARNING_ALGOS,
    METHODS,
    PLUGIN_TAG,
    AccConfig,
    AlgoConfig,
    D3pgConfig,
    DcaccConfig,
    DctMarlConfig,
    DecMarlConfig,
    DwocConfig,
    KalmanConfig,
    LebMarlConfig,
    PathCaccConfig,
    PloegCaccConfig,
)
from dct.methods import senses as method_senses

MAX_SEED = 2**32 - 1  # seeds are uint32 everywhere they go (numpy, torch, SUMO)
MAX_DELAY_MS = 60_000.0  # a minute: longer delays or ages are not a radio any more
MAX_SYNTHETIC_COUNT = 1000
MAX_SYNTHETIC_SAMPLES = 2_000_000  # generated sample by sample: ~seconds at this size


def _refuse_moved(data: Any, moved: dict[str, str]) -> Any:
    """A clear error for a field that moved: the old name and the one knob that replaced it."""
    if isinstance(data, dict):
        for old, new in moved.items():
            if old in data:
                raise ValueError(f"{old} was removed: use {new}")
    return data


# --------------------------------------------------------------------------- platoon and reward
class PlatoonConfig(_Section):
    """The vehicles: linear CAV model (eq. 1), CTHP spacing (eq. 2-3) and limits (Table I)."""

    n_vehicles: int = Field(6, ge=2, le=32, description="vehicles incl. the leader (index 0)")
    dt_s: float = Field(0.1, ge=0.001, le=1.0, description="control and simulation step, s")
    tau_s: float = Field(0.5, gt=0, le=60, description="driveline time constant tau, s (at least dt_s)")
    tau_range_s: tuple[Annotated[float, Field(gt=0, le=60)], Annotated[float, Field(gt=0, le=60)]] | None = Field(
        None, description="if set, each follower's tau is drawn uniformly from [low, high] s when its episode "
        "starts and kept for the episode (heterogeneous actuators; low >= dt_s); unset: every follower has tau_s"
    )
    headway_s: float = Field(1.0, ge=0, le=60, description="constant time headway h, s")
    standstill_m: float = Field(2.0, ge=0, le=1000, description="standstill distance d0, m")
    length_m: float = Field(4.5, gt=0, le=100, description="vehicle length l, m")
    d_safe_m: float = Field(2.0, ge=0, le=1000, description="safe bumper-to-bumper distance of the reward, m")
    accel_min_mps2: float = Field(-3.0, lt=0, ge=-100, description="lower bound of command u and acceleration, m/s^2")
    accel_max_mps2: float = Field(3.0, gt=0, le=100, description="upper bound of command u and acceleration, m/s^2")
    speed_max_mps: float = Field(30.0, gt=0, le=200, description="speed limit, m/s")
    radar: bool = Field(
        False, description="learning agents also sense the predecessor's gap and speed locally (no channel)"
    )
    init_gap_noise_m: float = Field(
        0.0, ge=0, le=1000, description="std of a random offset on the initial gaps (training variety), m"
    )


class RewardConfig(_Section):
    """Weights of the reward (eq. 15-16): r = -(w1 e_p^2 + w2 e_v^2 + w3 jerk + w4 ReLU(d_safe - gap))."""

    w_gap: float = Field(1.0, ge=0, description="w1, weight of the squared spacing error")
    w_speed: float = Field(1.0, ge=0, description="w2, weight of the squared speed error")
    w_jerk: float = Field(0.1, ge=0, description="w3, weight of the normalised squared jerk")
    w_safe: float = Field(10.0, ge=0, description="w4, weight of the safe-distance violation")

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        return _refuse_moved(data, {"collision_penalty": "train.crash_reward (the one collision cost; learner-side)"})


# --------------------------------------------------------------------------- safety layer
class SafetyConfig(_Section):
    """Stopping-distance filter every controller's command goes through (dct/platoon/safety.py).

    From the radar gap and relative speed and the follower's own speed and acceleration it caps the
    command u so that, if the predecessor brakes at brake_mps2 from any instant, the follower
    (braking at -platoon.accel_min_mps2 through the actuator lag tau) stops at least min_gap_m behind.
    """

    enabled: bool = Field(True, description="filter every command (learned and classical); false: raw commands")
    min_gap_m: float = Field(
        1.5, ge=0, description="bumper-to-bumper gap left when both vehicles have stopped in the worst case, m"
    )
    brake_mps2: float | None = Field(
        None, gt=0, description="worst-case deceleration of the predecessor, m/s^2 (null: -platoon.accel_min_mps2)"
    )
    learner_action: Literal["proposed", "executed"] = Field(
        "proposed", description="action a learner stores for its critic: the policy's proposal (the filter is "
        "then part of the environment) or the filtered command the vehicle executed"
    )
    learner_penalty: float = Field(
        1.0, ge=0, description="learner-side: subtracted from the stored reward per (m/s^2)^2 the filter cut off "
        "(teaches the policy not to lean on the filter; logged rewards and metrics stay the paper's)"
    )


# --------------------------------------------------------------------------- leader
class SyntheticLeaderConfig(_Section):
    """Seeded stop-and-go profiles for training variety."""

    count: int = Field(8, ge=1, le=MAX_SYNTHETIC_COUNT, description="how many synthetic profiles to generate")
    duration_s: float = Field(70.0, gt=0, le=86_400, description="length of each profile, s")
    mean_speed_mps: float = Field(7.0, gt=0, le=200, description="mean cruising speed, m/s")
    wave_amplitude_mps: float = Field(3.0, ge=0, le=200, description="amplitude of the stop-and-go waves, m/s")
    wave_period_s: tuple[Annotated[float, Field(gt=0, le=86_400)], Annotated[float, Field(gt=0, le=86_400)]] = Field(
        (15.0, 40.0), description="range of the wave periods, s (drawn uniformly; each > 0, low <= high)"
    )
    accel_limit_mps2: float = Field(2.0, gt=0, le=100, description="bound on the leader's acceleration, m/s^2")
    mean_speed_range_mps: (
        tuple[Annotated[float, Field(ge=0, le=200)], Annotated[float, Field(ge=0, le=200)]] | None
    ) = Field(
        None, description="if set, each profile's mean speed is drawn uniformly from [low, high] m/s instead of "
        "mean_speed_mps (a distribution that covers the speeds users drive, e.g. [2, 26])"
    )
    brakes_per_minute: float = Field(
        0.0, ge=0, le=60, description="hard braking events per minute (Poisson): the leader brakes at "
        "brake_limit_mps2 to 0-70 % of its speed and holds it 3-10 s"
    )
    brake_limit_mps2: float | None = Field(
        None, gt=0, le=100, description="bound on the leader's deceleration, m/s^2 (unset: accel_limit_mps2)"
    )
    share: float | None = Field(
        None, ge=0, le=1, description="leader.source mixed only: the chance that a training episode draws one of "
        "the synthetic profiles (unset: every profile of the pool is equally likely)"
    )

    @model_validator(mode="after")
    def _periods(self) -> SyntheticLeaderConfig:
        if self.wave_period_s[0] > self.wave_period_s[1]:
            raise ValueError("wave_period_s is a range [low, high] with low <= high")
        if self.mean_speed_range_mps is not None and self.mean_speed_range_mps[0] > self.mean_speed_range_mps[1]:
            raise ValueError("mean_speed_range_mps is a range [low, high] with low <= high")
        return self


class LeaderConfig(_Section):
    """Where the uncontrolled leader's speed profile comes from."""

    source: Literal["ngsim", "csv", "synthetic", "mixed"] = Field(
        "ngsim",
        description="ngsim: bundled I-80 profiles by name; csv: paths to CSV files; "
        "synthetic: generated stop-and-go; mixed: profiles plus synthetic ones",
    )
    profiles: list[str] = Field(
        default_factory=lambda: ["i80_0400_veh2139"],
        description="bundled profile names (see `dct leaders`) or CSV paths; training draws from these",
    )
    ngsim_vehicle_id: int | None = Field(
        None, description="for raw NGSIM trajectory files: which Vehicle_ID to extract"
    )
    window_steps: int = Field(600, ge=10, le=1_000_000, description="episode length in steps (a window of the profile)")
    random_offset: bool = Field(
        True, description="training windows start at a random offset into the profile"
    )
    synthetic: SyntheticLeaderConfig = Field(default_factory=SyntheticLeaderConfig)


# --------------------------------------------------------------------------- simulator
class SumoConfig(_Section):
    """Settings of the SUMO backend."""

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        return _refuse_moved(data, _BACKGROUND_MOVED)

    extra_args: list[str] = Field(default_factory=list, description="extra sumo command-line arguments")
    fcd_path: str | None = Field(
        None, description="also write SUMO floating-car data (FCD) here, for replay in sumo-gui"
    )


class BackgroundConfig(_Section):
    """Background traffic beside the platoon (it matters to the cv2x channel only): by default the channel
    draws it as transmitters on a ring road around the platoon; with in_sumo, SUMO drives it as vehicles."""

    per_km: float = Field(0.0, ge=0, description="background vehicles per km on each neighbouring lane")
    lanes: int = Field(2, ge=0, le=4, description="neighbouring lanes with background traffic")
    speed_mps: float = Field(8.0, gt=0, description="speed of the background traffic, m/s")
    in_sumo: bool = Field(
        False, description="SUMO drives the background as vehicles (sim.backend sumo); false: the channel draws it"
    )


_BACKGROUND_MOVED = {f"background_{k}": f"sim.background.{k}" for k in ("per_km", "lanes", "speed_mps")}


class SimConfig(_Section):
    """Which simulator moves the vehicles and how many platoons run at once."""

    backend: Literal["numpy", "sumo"] = Field("numpy", description="numpy twin or SUMO via libsumo")
    kernel: Literal["numpy", "numba"] | None = Field(
        None,
        description="who computes the env step (safety filter, lag model, reward, mailbox, C-V2X and abstract "
        "channel; SUMO keeps its own step): the numpy reference or its numba twin (the same numbers bit for bit, "
        "faster; the `fast` extra); null: numba when it imports",
    )
    road_length_m: float = Field(1000.0, gt=0, le=1_000_000, description="length of the road, m")
    envs: int = Field(1, ge=1, le=256, description="E: platoons simulated at once (vector env)")
    background: BackgroundConfig = Field(default_factory=BackgroundConfig)
    sumo: SumoConfig = Field(default_factory=SumoConfig)

    @model_validator(mode="after")
    def _sumo_background(self) -> SimConfig:
        if self.background.in_sumo and self.backend != "sumo":
            raise ValueError("background.in_sumo needs backend sumo (the numpy twin has no vehicles to drive)")
        return self


# --------------------------------------------------------------------------- channel
class LossConfig(_Section):
    """Packet loss of the abstract channel or of an impairment layer."""

    kind: Literal["none", "bernoulli", "gilbert-elliott", "outage"] = "none"
    p: float = Field(0.0, ge=0, le=1, description="bernoulli: loss probability per packet")
    p_good_to_bad: float = Field(0.05, ge=0, le=1, description="gilbert-elliott: P(good -> bad) per step")
    p_bad_to_good: float = Field(0.3, ge=0, le=1, description="gilbert-elliott: P(bad -> good) per step")
    loss_good: float = Field(0.0, ge=0, le=1, description="gilbert-elliott: loss probability in good state")
    loss_bad: float = Field(1.0, ge=0, le=1, description="gilbert-elliott: loss probability in bad state")
    outage_from_step: int = Field(0, ge=0, description="outage: first channel step of a total blackout")
    outage_steps: int = Field(0, ge=0, description="outage: how many steps every packet is lost, then none")


class DelayConfig(_Section):
    """Transmission delay of the abstract channel or extra delay of an impairment layer, ms."""

    kind: Literal["none", "constant", "uniform", "exponential"] = "none"
    ms: float = Field(0.0, ge=0, le=MAX_DELAY_MS, description="constant: the delay, ms")
    low_ms: float = Field(0.0, ge=0, le=MAX_DELAY_MS, description="uniform: lower bound, ms")
    high_ms: float = Field(0.0, ge=0, le=MAX_DELAY_MS, description="uniform: upper bound, ms")
    mean_ms: float = Field(0.0, ge=0, le=MAX_DELAY_MS, description="exponential: mean, ms")

    @model_validator(mode="after")
    def _bounds(self) -> DelayConfig:
        if self.kind == "uniform" and self.high_ms < self.low_ms:
            raise ValueError("uniform delay needs high_ms >= low_ms")
        return self


class ImpairConfig(_Section):
    """Extra loss and delay layered on top of the channel model (robustness sweeps)."""

    loss: LossConfig = Field(default_factory=LossConfig)
    delay: DelayConfig = Field(default_factory=DelayConfig)


class AbstractChannelConfig(_Section):
    """Statistical channel: loss and delay drawn per packet, independent of geometry."""

    loss: LossConfig = Field(default_factory=lambda: LossConfig(kind="bernoulli", p=0.2))
    delay: DelayConfig = Field(default_factory=lambda: DelayConfig(kind="uniform", low_ms=10, high_ms=100))


class Cv2xConfig(_Section):
    """C-V2X mode-4 link model (3GPP TR 36.885 highway, paper Table I)."""

    tx_power_dbm: float = Field(23.0, description="transmit power, dBm")
    antenna_gain_db: float = Field(3.0, description="antenna gain at each end, dB")
    bandwidth_mhz: float = Field(10.0, gt=0, description="channel bandwidth, MHz (50 RBs)")
    subchannels: int = Field(4, ge=1, le=100, description="subchannels per subframe")
    rbs_per_subchannel: int = Field(10, ge=1, le=500, description="resource blocks per subchannel")
    noise_figure_db: float = Field(9.0, description="receiver noise figure, dB")
    packet_bytes: int = Field(190, ge=1, le=1_000_000, description="packet size, bytes")
    interval_ms: float = Field(100.0, gt=0, le=MAX_DELAY_MS, description="message transmission interval, ms")
    pathloss_exponent: float = Field(2.15, gt=0, description="n of PL(d) = A0 + 10 n log10(d/d0)")
    pathloss_a0_db: float = Field(47.86, description="A0, path loss at d0 = 1 m, dB")
    shadowing_std_db: float = Field(3.0, ge=0, description="sigma of the log-normal shadowing, dB")
    shadowing_decorrelation_m: float = Field(25.0, gt=0, description="shadowing decorrelation distance, m")
    reselection_min: int = Field(5, ge=1, le=10_000, description="SPS reselection counter lower bound")
    reselection_max: int = Field(15, ge=1, le=10_000, description="SPS reselection counter upper bound")
    keep_probability: float = Field(0.8, ge=0, le=1, description="probability to keep the reservation")
    candidate_fraction: float = Field(0.2, gt=0, le=1, description="share of least-used resources to choose from")
    processing_ms: float = Field(2.0, ge=0, le=MAX_DELAY_MS, description="processing delay added to each packet, ms")
    lane_width_m: float = Field(3.5, gt=0, description="lateral offset between lanes, m")

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        return _refuse_moved(data, _BACKGROUND_MOVED)


class ChannelConfig(_Section):
    """The V2V channel every broadcast goes through."""

    model: Literal["ideal", "abstract", "cv2x"] = Field("ideal", description="which channel model")
    max_age_ms: float = Field(
        500.0, gt=0, le=MAX_DELAY_MS, description="a received sample older than this counts as unavailable, ms"
    )
    abstract: AbstractChannelConfig = Field(default_factory=AbstractChannelConfig)
    cv2x: Cv2xConfig = Field(default_factory=Cv2xConfig)
    impair: ImpairConfig = Field(default_factory=ImpairConfig)


# --------------------------------------------------------------------------- train / eval / record
MAX_BLACKOUT_S = 1.0e7  # an upper bound on onset and duration (longer than any episode)
_Seconds = Annotated[float, Field(ge=0, le=MAX_BLACKOUT_S)]


class BlackoutMixConfig(_Section):
    """Training episodes in which V2V goes dark for a while, so a learner meets stale and missing samples.

    Each training episode draws, with probability `fraction`, one window of its own (onset and duration
    uniform in their ranges, on the random stream `blackout`) in which no packet reaches any vehicle of
    that platoon; the mailbox's held samples then age out as they do in a real outage. Evaluation never
    draws windows, and a fraction of 0 draws nothing, so every other random draw stays as it was.
    """

    fraction: float = Field(0.0, ge=0, le=1, description="share of training episodes that get a blackout window")
    onset_s: tuple[_Seconds, _Seconds] = Field(
        (0.0, 0.0), description="range [low, high] of the window's start, s into the episode (high within it)"
    )
    duration_s: tuple[_Seconds, _Seconds] | None = Field(
        None, description="range [low, high] of the window's length, s (cut at the episode's end); "
        "null: the window lasts the rest of the episode"
    )

    @model_validator(mode="after")
    def _ranges(self) -> BlackoutMixConfig:
        for name in ("onset_s", "duration_s"):
            pair = getattr(self, name)
            if pair is not None and pair[0] > pair[1]:
                raise ValueError(f"{name} is a range [low, high] with low <= high")
        return self


class TrainConfig(_Section):
    """Training budget and optimiser settings (paper sec. V-A)."""

    total_steps: int = Field(1_000_000, ge=1, le=10**10, description="env steps (per platoon summed over E envs)")
    gamma: float = Field(
        0.95, ge=0, lt=1, description="discount factor (the paper's 0.99 learned far slower here; README, Learning)"
    )
    lr_actor: float = Field(3.0e-4, gt=0, description="actor learning rate")
    lr_critic: float = Field(2.5e-4, gt=0, description="critic learning rate")
    lr_prior: float = Field(1.0e-3, gt=0, description="prior network learning rate")
    batch_size: int = Field(256, ge=1, le=1_000_000, description="minibatch size")
    buffer_size: int = Field(200_000, ge=1, le=100_000_000, description="replay buffer capacity, transitions")
    warmup_steps: int = Field(5_000, ge=0, description="random actions before learning starts, env steps")
    update_every_steps: int = Field(1, ge=1, description="run updates every this many vector-env steps")
    updates_per_step: float = Field(
        1.0, gt=0, description="gradient updates per vector-env step (update-to-data ratio times E)"
    )
    lr_final_fraction: float | None = Field(
        None, ge=0, le=1, description="if set, every learning rate (actor, critic, entropy, prior) decays "
        "linearly from the end of the warm-up to this fraction of itself at total_steps, so the final "
        "checkpoint is not one draw of a still-moving policy (unset: constant rates, the paper)"
    )
    polyak: float = Field(0.005, gt=0, le=1, description="beta: target <- beta*online + (1-beta)*target")
    grad_clip: float = Field(10.0, gt=0, description="max gradient norm")
    shaping: Literal["paper", "dct"] = Field(
        "paper", description="learner-side reward: paper = -k·log(1+|r|/k) on every reward and a fixed crash "
        "price for all agents (dct's original learner); dct = a real knee (r itself up to k, log beyond), the "
        "crash priced below any continuation and charged to the vehicles involved (README, Learning)"
    )
    reward_knee: float = Field(
        1.0, gt=0, description="learner-side: k of the compression (shaping dct: |r| <= k is kept as it is, "
        "beyond it grows as k·(1 + log(|r|/k)); shaping paper: -k·log(1+|r|/k) everywhere)"
    )
    crash_reward: float = Field(
        -1.0e4, lt=0, description="learner-side: raw per-step reward a collision is worth for the rest of the "
        "discounted episode (shaping dct: or the worst reward the platoon can reach, if that is lower)"
    )
    smooth_weight: float = Field(
        0.0, ge=0, description="CAPS-style temporal smoothness of the actor: weight on the squared command "
        "rate (m/s^3)^2 of the policy mean between consecutive replayed states (0: the paper's actor loss)"
    )
    blackout: BlackoutMixConfig = Field(default_factory=BlackoutMixConfig)


class EvalConfig(_Section):
    """Evaluation set: every profile x every seed is one episode."""

    profiles: list[str] = Field(
        default_factory=lambda: ["i80_0400_veh2139"], max_length=10_000, description="bundled names or CSV paths"
    )
    splits: list[Literal["train", "test"]] = Field(
        default_factory=list, max_length=2, description="bundled splits evaluated besides `profiles` (test: 42 NGSIM "
        "I-80 leaders never trained on); metrics.json reports each split apart, the headline is the non-test episodes"
    )
    seeds: list[Annotated[int, Field(ge=0, le=MAX_SEED)]] = Field(
        default_factory=lambda: [0], max_length=10_000, description="channel/sim seeds per profile"
    )
    offset_steps: int = Field(0, ge=0, le=10_000_000, description="evaluation windows start at this step of the profile")
    comfort_norm_mps2: float = Field(
        0.3, gt=0, description="a_norm of the comfort index G_i: largest comfortable change per step, m/s^2"
    )


class RecordConfig(_Section):
    """What goes into log.mcap."""

    every_step: bool = Field(True, description="log every env step (state, delays, drops, adjacency)")
    checkpoint_every_steps: int = Field(50_000, ge=1, description="attach a checkpoint every this many steps")
    scene: bool | None = Field(
        None, description="also log the 3D view (/scene/env<e>, /tf) for Foxglove's 3D panel; "
        "unset: on for evaluation logs, off for training logs (which run far longer)",
    )
    scene_envs: list[Annotated[int, Field(ge=0)]] = Field(
        default_factory=lambda: [0], min_length=1, max_length=64,
        description="the envs of a vector run the 3D view draws (default env 0, the one the shipped Foxglove "
        "layout follows), so its cost does not grow with the run's env count; an index a run does not have "
        "is not drawn; every env's steps are logged all the same, and `dct scene RUN --env E` draws any later",
    )


class Recipe(_Section):
    """One experiment."""

    name: str = Field(..., pattern=r"^[a-z0-9][a-z0-9_.-]{0,63}$", description="short slug used in run ids")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="root seed of every random stream")
    platoon: PlatoonConfig = Field(default_factory=PlatoonConfig)
    reward: RewardConfig = Field(default_factory=RewardConfig)
    safety: SafetyConfig = Field(default_factory=SafetyConfig)
    leader: LeaderConfig = Field(default_factory=LeaderConfig)
    sim: SimConfig = Field(default_factory=SimConfig)
    channel: ChannelConfig = Field(default_factory=ChannelConfig)
    algo: AlgoConfig
    train: TrainConfig = Field(default_factory=TrainConfig)
    eval: EvalConfig = Field(default_factory=EvalConfig)
    record: RecordConfig = Field(default_factory=RecordConfig)

    @model_validator(mode="after")
    def _physical(self) -> Recipe:
        p = self.platoon
        if p.tau_s < p.dt_s:
            raise ValueError(f"platoon.tau_s ({p.tau_s} s) must be at least platoon.dt_s ({p.dt_s} s): "
                             "a faster driveline than the control step is not simulated stably")
        if p.tau_range_s is not None:
            low, high = p.tau_range_s
            if low > high:
                raise ValueError("platoon.tau_range_s is a range [low, high] with low <= high")
            if low < p.dt_s:
                raise ValueError(f"platoon.tau_range_s: low ({low} s) must be at least platoon.dt_s ({p.dt_s} s)")
        for where, loss in (("channel.abstract.loss", self.channel.abstract.loss), ("channel.impair.loss", self.channel.impair.loss)):
            if loss.kind == "outage" and loss.outage_from_step >= self.leader.window_steps:
                raise ValueError(f"{where}.outage_from_step ({loss.outage_from_step}) is not inside the episode "
                                 f"(leader.window_steps = {self.leader.window_steps} steps): the outage never starts")
        if self.leader.source in ("ngsim", "csv") and not self.leader.profiles:
            raise ValueError(f"leader.profiles is empty: leader.source {self.leader.source} draws every training "
                             "episode from these (name one, or use leader.source: synthetic)")
        if self.leader.synthetic.share is not None and (self.leader.source != "mixed" or not self.leader.profiles):
            raise ValueError("leader.synthetic.share weighs synthetic against recorded profiles: "
                             "it needs leader.source: mixed and at least one of leader.profiles")
        if self.leader.source in ("synthetic", "mixed"):
            syn = self.leader.synthetic
            samples = syn.count * (syn.duration_s / p.dt_s + 1)
            if samples > MAX_SYNTHETIC_SAMPLES:
                raise ValueError(
                    f"leader.synthetic: count x duration_s / dt_s = {samples:,.0f} samples, "
                    f"at most {MAX_SYNTHETIC_SAMPLES:,} (lower count or duration_s)"
                )
        return self

    @property
    def senses(self) -> str:
        """What its method drives on (methods.senses: radar, V2V, a residual base's radar), for the tables."""
        return method_senses(self.algo.name, self.platoon.radar, getattr(self.algo, "residual", None) is not None)

    @property
    def is_learning(self) -> bool:
        # a plugin is judged as a frozen policy: dct never trains it
        return self.algo.name in METHODS and METHODS[self.algo.name].learns

    @property
    def n_agents(self) -> int:
        return self.platoon.n_vehicles - 1

    def same_experiment(self, other: Recipe | None) -> bool:
        """Equal in every resolved field but the name (a sweep's cell may rename a recipe)."""
        return other is not None and self.model_dump(exclude={"name"}) == other.model_dump(exclude={"name"})


# --------------------------------------------------------------------------- strict YAML
def parse_yaml(text: str, source: str = "<recipe>") -> Any:
    """Parse YAML strictly (dct.core.safeload: plain data, no duplicate keys, `1e-3` a float, depth, size and
    integer length bounded); any problem is a RecipeError naming `source` and where."""
    return load_yaml(text, source, RecipeError)


# --------------------------------------------------------------------------- --set overrides
# One grammar for `dct eval/train/recipe/channel --set` and for a sweep's `set`, `axes` and `--set`:
# PATH=VALUE, PATH a dotted field path, VALUE strict YAML (empty: null). A dotted leaf sets one field and
# keeps the rest of its section; a whole section (`channel={...}`) replaces it. `algo=NAME` is the
# method NAME with its defaults (the section {name: NAME}), so `--set algo=dwoc` means the same to
# every command, as a sweep's `algo: [dct-marl, dwoc]` axis always did; `algo.name=dwoc` keeps the
# other algo fields (and fails if the new method does not take them).
FIELD_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


def parse_override(item: str) -> tuple[str, Any]:
    """`a.b=value` -> ("a.b", value parsed as YAML; None when empty)."""
    if "=" not in item:
        raise RecipeError(f"override {item!r}: expected KEY.PATH=VALUE")
    path, raw = (s.strip() for s in item.split("=", 1))
    if not FIELD_PATH.match(path):
        raise RecipeError(f"override {item!r}: {path!r} is not a field path like channel.impair.loss.p")
    return path, parse_yaml(raw, source=f"override {path}") if raw else None


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """`a.b=value` strings -> {path: value} (a repeated path: the last value)."""
    return dict(parse_override(item) for item in items or [])


def set_path(data: dict, path: str, value: Any) -> None:
    """Set a dotted field path in a nested dict, creating sections on the way (see the grammar above)."""
    import copy

    keys = path.split(".")
    node = data
    for key in keys[:-1]:
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        if not isinstance(child, dict):
            raise RecipeError(f"{path}: {key!r} is not a section")
        node = child
    if path == "algo" and isinstance(value, str):
        value = {"name": value}  # a method name replaces the algo section whole (its defaults)
    node[keys[-1]] = copy.deepcopy(value)


def apply_overrides(data: dict, overrides: list[str] | None) -> dict:
    """Apply `a.b.c=value` overrides in order to a copy of a nested dict; returns the copy."""
    import copy

    out = copy.deepcopy(data)
    for item in overrides or []:
        path, value = parse_override(item)
        try:
            set_path(out, path, value)
        except RecipeError as exc:
            raise RecipeError(f"override {item!r}: {exc}") from None
    return out


def _format_validation(exc: ValidationError, source: str) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not (isinstance(p, str) and p in _ALGO_TAGS))
        msg = err["msg"]
        if err["type"] == BOOL_NUMBER:  # raised by the section, about one of its fields
            loc = ".".join(p for p in (loc, str(err["ctx"]["field"])) if p)
        tag = err["loc"][1] if len(err["loc"]) > 2 and err["loc"][0] == "algo" else None
        if err["type"] == "extra_forbidden" and tag in _ALGO_TAGS:
            msg = f"{tag} does not use this field ({METHODS[tag].config.__name__} has no {err['loc'][-1]!r})"
        if not loc and msg.startswith("Value error, "):  # a check across sections: its message names the fields
            parts.append(msg.removeprefix("Value error, "))
            continue
        parts.append(f"{loc or '(top)'}: {msg}")
    return f"{source}: " + "; ".join(parts)


_ALGO_TAGS = {*METHODS, PLUGIN_TAG}


def recipe_from_dict(data: Any, source: str = "<recipe>") -> Recipe:
    """Validate a dict into a Recipe; errors name the field path and the reason."""
    if not isinstance(data, dict):
        raise RecipeError(f"{source}: a recipe is a mapping of sections, got {type(data).__name__}")
    try:
        return Recipe.model_validate(data)
    except ValidationError as exc:
        raise RecipeError(_format_validation(exc, source)) from None


STORED_RECIPE = "resolved.yaml"  # a run's fully resolved recipe, as the registry stores it


def load_recipe_dict(path: str | Path, overrides: list[str] | None = None) -> dict:
    """Read a recipe file into a dict with overrides applied (not yet validated).

    A run's stored resolved.yaml written by an older dct is upgraded first (`upgrade_stored`)."""
    p = Path(path)
    if not p.is_file():
        raise RecipeError(f"recipe file not found: {p}")
    data = parse_yaml(read_text(p, "recipe", max_bytes=MAX_YAML_CHARS, error=RecipeError), source=str(p))
    if not isinstance(data, dict):
        raise RecipeError(f"{p}: a recipe is a mapping of sections")
    if p.name == STORED_RECIPE:
        data = upgrade_stored(data)
    return apply_overrides(data, overrides)


def upgrade_stored(data: dict) -> dict:
    """A resolved recipe of an older dct in today's fields, with the behaviour it had.

    Resolved recipes spell out every default, so they carry the fields that moved or that a method never
    used: those are dropped (the old code ignored them) or moved (background traffic: SUMO's when SUMO
    drove it, the channel's otherwise). Only stored runs go through here; a user's recipe is refused.
    """
    import copy

    out = copy.deepcopy(data)
    reward = out.get("reward") or {}
    if reward.get("collision_penalty", 0.0) == 0.0:
        reward.pop("collision_penalty", None)
    sim, cv2x = out.setdefault("sim", {}) or {}, (out.get("channel") or {}).get("cv2x") or {}
    sumo = sim.get("sumo") or {}
    old = {k: (sumo.pop(f"background_{k}", None), cv2x.pop(f"background_{k}", None))
           for k in ("per_km", "lanes", "speed_mps")}
    if any(v is not None for pair in old.values() for v in pair) and "background" not in sim:
        in_sumo = sim.get("backend") == "sumo" and (old["per_km"][0] or 0) > 0 and (old["lanes"][0] or 0) > 0
        pick = 0 if in_sumo else 1
        sim["background"] = {k: v[pick] for k, v in old.items() if v[pick] is not None}
        sim["background"]["in_sumo"] = in_sumo
    algo = out.get("algo")
    if isinstance(algo, dict) and algo.get("name") in METHODS:
        fields = METHODS[algo["name"]].config.model_fields
        out["algo"] = {k: v for k, v in algo.items() if k in fields}
        residual = out["algo"].get("residual")
        for section in (out["algo"], residual.get("base") if isinstance(residual, dict) else None):
            _pin_acc_degraded(section)
    return out


def _pin_acc_degraded(section: dict | None) -> None:
    """A stored CACC section without `degraded` was resolved before the kalman mode: it drove ACC when stale."""
    if isinstance(section, dict) and section.get("name") in DEGRADABLE_ALGOS and "degraded" not in section:
        section["degraded"] = DEGRADED_ACC


def load_recipe(path: str | Path, overrides: list[str] | None = None) -> Recipe:
    """Load, override and validate a recipe file."""
    return recipe_from_dict(load_recipe_dict(path, overrides), source=str(path))


def recipe_to_yaml(recipe: Recipe) -> str:
    """The fully resolved recipe as YAML (every default spelled out)."""
    return yaml.safe_dump(recipe.model_dump(mode="json"), sort_keys=False)


def recipe_schema() -> dict:
    """JSON Schema of a recipe."""
    return Recipe.model_json_schema()
