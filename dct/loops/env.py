"""PlatoonEnv core: E platoons stepped as stacked arrays (leader profile -> sim -> channel -> observations)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dct.channel.abstract import off_diagonal
from dct.channel.factory import make_channel
from dct.channel.kernel import NUMBA, resolve_kernel
from dct.channel.mailbox import make_mailbox
from dct.core import seeding
from dct.core.recipe import Recipe
from dct.core.step_arrays import StepArrays
from dct.data.leaders import LeaderProfile
from dct.platoon.dynamics import START_MARGIN_M, desired_gap_m, step_vehicles, tracking_errors
from dct.platoon.observe import Observation
from dct.platoon.reward import reward as reward_fn
from dct.platoon.safety import filter_command
from dct.sim.factory import make_simulator


@dataclass(frozen=True)
class _KernelConstants:
    """The recipe's numbers the compiled step takes, as plain floats read once (not per step)."""

    accel_min_mps2: float
    accel_max_mps2: float
    safety_on: bool
    dynamics: tuple  # dynamics_step's trailing arguments, dt_s .. brake_pred_mps2
    reward: tuple  # step_record's trailing arguments, length_m .. w_safe
    radar: tuple  # observe_state's trailing arguments, length_m .. headway_s


def _kernel_constants(recipe: Recipe) -> _KernelConstants:
    cfg, safety, w = recipe.platoon, recipe.safety, recipe.reward
    brake_f = -cfg.accel_min_mps2
    radar = (float(cfg.length_m), float(cfg.standstill_m), float(cfg.headway_s))
    return _KernelConstants(
        accel_min_mps2=float(cfg.accel_min_mps2), accel_max_mps2=float(cfg.accel_max_mps2),
        safety_on=bool(safety.enabled),
        dynamics=(float(cfg.dt_s), float(cfg.accel_min_mps2), float(cfg.accel_max_mps2), float(cfg.speed_max_mps),
                  float(safety.min_gap_m), float(safety.brake_mps2 if safety.brake_mps2 is not None else brake_f)),
        reward=(*radar, float(cfg.dt_s), float(cfg.accel_min_mps2), float(cfg.accel_max_mps2), float(cfg.d_safe_m),
                float(w.w_gap), float(w.w_speed), float(w.w_jerk), float(w.w_safe)),
        radar=radar,
    )


@dataclass(frozen=True)
class EpisodeSpec:
    """What one env drives in its next episode: a leader window and the seed it was drawn with."""

    profile: LeaderProfile
    offset: int
    seed: int = 0
    # V2V blackout of this episode (training's blackout mix): broadcasts of episode steps [first, end) are lost
    blackout_steps: tuple[int, int] | None = None


@dataclass(frozen=True)
class StepResult:
    obs: Observation
    final_obs: Observation  # last observation of an episode that ended this step (== obs otherwise)
    reward: np.ndarray  # (E, N-1) per agent (followers)
    terminated: np.ndarray  # (E,) collision
    truncated: np.ndarray  # (E,) window exhausted
    arrays: StepArrays  # what the recorder logs


class VecPlatoonEnv:
    """A vector env of E platoons sharing one simulator run and one channel model.

    Step t: the controllers' commands (decided on the observation of step t) drive the CAV model; the
    backend moves the vehicles; every vehicle broadcasts its new state; the mailbox yields the
    observation of step t+1. The StepArrays of step t+1 carry the state after the step and the
    delays / drops / adjacency that the decision of step t was based on.
    """

    def __init__(
        self, recipe: Recipe, n_envs: int | None = None, seed: int | None = None, first_episode: int = 0
    ):
        self.recipe = recipe
        self.cfg = recipe.platoon
        self.E = n_envs or recipe.sim.envs
        self.N = self.cfg.n_vehicles
        self.T = recipe.leader.window_steps
        self.seed = recipe.seed if seed is None else seed
        # before the simulator starts: an explicit numba that does not import stops here, nothing to close
        self.kernel = resolve_kernel(recipe.sim.kernel)  # numpy or numba: the same numbers either way
        self._fast = None  # kernel numpy: the reference functions; numba: dct.platoon.numba_kernels
        if self.kernel == NUMBA:
            from dct.platoon import numba_kernels  # numba is optional: imported only when this kernel runs

            self._fast = numba_kernels
            self._consts = _kernel_constants(recipe)
        self.sim = make_simulator(recipe, self.E, self.seed, self.kernel)
        traffic = recipe.sim.background
        # background the channel draws itself; SUMO's own background vehicles come with every transmit
        self.channel = make_channel(recipe.channel, self.cfg.dt_s, None if traffic.in_sumo else traffic, self.kernel)
        self.channel.reset(self.E, self.N, seeding.rng(self.seed, "channel"))
        self.mailbox = make_mailbox(self.kernel, self.E, self.N, 4, self.cfg.dt_s, recipe.channel.max_age_ms)
        self._init_rng = seeding.rng(self.seed, "sim")
        # a stream of its own: drawing lags leaves every other stream (and so the default platoon) as it was
        self._tau_rng = seeding.rng(self.seed, "tau")
        self.tau_s = np.full((self.E, self.N), self.cfg.tau_s)  # each vehicle's driveline lag this episode
        self.tick = 0  # global step counter (channel time), monotonic across episodes
        self.step_in_episode = np.zeros(self.E, dtype=np.int64)
        self.episode = np.full(self.E, first_episode - 1, dtype=np.int64)
        self.specs: list[EpisodeSpec | None] = [None] * self.E
        # each env's blackout window [first, end) of episode steps, [-1, -1) (never) without one
        self._dark_first = np.full(self.E, -1, dtype=np.int64)
        self._dark_end = np.full(self.E, -1, dtype=np.int64)
        # (self._dark_first < self._dark_end).any(), cached for speed: _black_out runs on every step and
        # reset, and outside blackout-mix training no env has a window; the flag skips its mask, which is
        # 3-7 % of a numba-kernel step at 1-64 envs. _place, the window arrays' only writer, refreshes it.
        self._any_window = False
        self.leader_speed = np.zeros((self.E, self.T + 1))
        self.leader_accel = np.zeros((self.E, self.T + 1))
        self.speed = np.zeros((self.E, self.N))
        self.accel = np.zeros((self.E, self.N))
        self.position = np.zeros((self.E, self.N))
        self.command = np.zeros((self.E, self.N))
        # the observation the next decision is taken on, and the drops / SINR of the broadcast behind it
        self._last_obs: Observation | None = None
        self._obs_drop = np.zeros((self.E, self.N, self.N), dtype=bool)
        self._obs_sinr: np.ndarray | None = None

    # ------------------------------------------------------------------ reset
    def reset(self, specs: list[EpisodeSpec], env_mask: np.ndarray | None = None) -> Observation:
        """Start new episodes in the envs of env_mask (default: all) from specs (one per env, by index)."""
        mask = np.ones(self.E, dtype=bool) if env_mask is None else np.asarray(env_mask, dtype=bool)
        self._place(specs, mask)
        obs = self._broadcast(self._black_out(self._transmit()))
        self.tick += 1
        return obs

    def _place(self, specs: list[EpisodeSpec], mask: np.ndarray) -> None:
        """Put the platoons of `mask` at their desired CTHP gaps, at the leader's initial speed."""
        cfg = self.cfg
        for e in np.flatnonzero(mask):
            spec = specs[e]
            self.leader_speed[e], self.leader_accel[e] = spec.profile.window(self.T, spec.offset)
            self.specs[e] = spec
            self._dark_first[e], self._dark_end[e] = spec.blackout_steps or (-1, -1)
        self._any_window = bool((self._dark_first < self._dark_end).any())
        v0 = self.leader_speed[:, :1] * np.ones((1, self.N))
        gaps = desired_gap_m(v0[:, 1:], cfg)
        if cfg.init_gap_noise_m > 0:
            noise = self._init_rng.normal(0.0, cfg.init_gap_noise_m, size=gaps.shape)
            gaps = np.maximum(gaps + noise, cfg.d_safe_m)
        position = np.zeros((self.E, self.N))
        position[:, 0] = START_MARGIN_M + (self.N - 1) * cfg.length_m + gaps.sum(axis=1)
        position[:, 1:] = position[:, :1] - np.cumsum(gaps + cfg.length_m, axis=1)
        # new arrays, not writes into the old: the last step's StepArrays of an autoreset env share them
        rows = mask[:, None]
        self.position = np.where(rows, position, self.position)
        self.speed = np.where(rows, v0, self.speed)
        accel = np.zeros((self.E, self.N))
        accel[:, 0] = self.leader_accel[:, 0]
        self.accel = np.where(rows, accel, self.accel)
        self.command = np.where(rows, 0.0, self.command)
        if cfg.tau_range_s is not None:
            low, high = cfg.tau_range_s
            self.tau_s = np.where(rows, self._tau_rng.uniform(low, high, size=(self.E, self.N)), self.tau_s)
        self.step_in_episode[mask] = 0
        self.episode[mask] += 1
        self.sim.reset(mask, self.position, self.speed)
        self.mailbox.reset(mask)

    # ------------------------------------------------------------------ step
    def step(
        self, command_mps2: np.ndarray, adjacency: np.ndarray | None = None,
        next_specs=None,  # indexable by env: a list of EpisodeSpec, or train.LazySpecs
    ) -> StepResult:
        """Apply follower commands (E, N-1); adjacency (E, N, N) is what each receiver used for them.

        With next_specs, envs whose episode ended start a new one at once: `obs` is then their first
        observation and `final_obs` the last one of the finished episode (for bootstrapping).
        """
        cfg, E, N = self.cfg, self.E, self.N
        decided_on, drop_used, sinr_used = self._last_obs, self._obs_drop, self._obs_sinr
        k = self.step_in_episode
        if self._fast is None:
            command, speed_next, accel_next, safety_delta = self._dynamics(command_mps2)
        else:
            command, speed_next, accel_next, safety_delta = self._dynamics_numba(command_mps2)
        accel_prev = self.accel
        position_next, hit = self.sim.step(speed_next)
        self.position, self.speed, self.accel, self.command = position_next, speed_next, accel_next, command
        if self._fast is None:
            self.step_in_episode = k + 1
            gap, spacing, speed_err = tracking_errors(position_next, speed_next, cfg)
            r = reward_fn(spacing, speed_err, accel_prev, accel_next, gap, cfg, self.recipe.reward)
            r[:, 0] = np.nan
            terminated = hit.copy()
            truncated = (self.step_in_episode >= self.T) & ~terminated
            step, t_s = self.step_in_episode.copy(), self.step_in_episode * cfg.dt_s
            delay_ms = np.where(decided_on.available, decided_on.age_ms, np.nan)
        else:
            errors, counters, t_s, flags, delay_ms = self._fast.step_record(
                position_next, speed_next, accel_prev, accel_next, hit, k, self.T, decided_on.available,
                decided_on.age_ms, *self._consts.reward)
            (gap, spacing, speed_err, r), (self.step_in_episode, step), (terminated, truncated) = errors, counters, flags
        adj = np.zeros((E, N, N), dtype=np.int8) if adjacency is None else adjacency.astype(np.int8)
        arrays = StepArrays(
            episode=self.episode.copy(),
            step=step,
            t_s=t_s,
            position_m=position_next,
            speed_mps=speed_next,
            accel_mps2=accel_next,
            command_mps2=command,
            gap_m=gap,
            spacing_error_m=spacing,
            speed_error_mps=speed_err,
            reward=r,
            collided=hit,
            delay_ms=delay_ms,
            dropped=drop_used,
            adjacency=adj,
            sinr_db=sinr_used,
            safety_delta_mps2=safety_delta,
        )
        raw = self._transmit()
        tx = self._black_out(raw)
        obs = final_obs = self._broadcast(tx)
        done = None if next_specs is None else terminated | truncated  # an eval batch resets nothing
        if done is not None and done.any():
            self._place(next_specs, done)
            # the new episode's first broadcast shares this tick's channel outcome, for the reset envs only
            # (under the new episode's blackout window)
            only_reset = done[:, None, None]
            fresh = self._black_out(type(raw)(
                delivered=raw.delivered & only_reset,
                delay_ms=np.where(only_reset, raw.delay_ms, np.nan),
                sinr_db=raw.sinr_db,
            ))
            seen = type(raw)(delivered=np.where(only_reset, fresh.delivered, tx.delivered), delay_ms=tx.delay_ms,
                             sinr_db=tx.sinr_db)
            obs = self._broadcast(fresh, seen)
        self.tick += 1
        return StepResult(
            obs=obs, final_obs=final_obs, reward=r[:, 1:], terminated=terminated, truncated=truncated,
            arrays=arrays,
        )

    def _dynamics(self, command_mps2: np.ndarray):
        """(command, speed_next, accel_next, safety delta or None), each (E, N): the followers' commands
        clipped and filtered, the leader's from its profile, one step of the lag model (the reference)."""
        cfg, E, N = self.cfg, self.E, self.N
        k = self.step_in_episode
        rows = np.arange(E)
        command = np.zeros((E, N))
        command[:, 1:] = np.clip(command_mps2, cfg.accel_min_mps2, cfg.accel_max_mps2)
        safety_delta = self._apply_safety(command) if self.recipe.safety.enabled else None
        command[:, 0] = self.leader_accel[rows, k + 1]
        tau = None if cfg.tau_range_s is None else self.tau_s
        _, speed_next, accel_next = step_vehicles(self.position, self.speed, self.accel, command, cfg, tau)
        speed_next[:, 0] = self.leader_speed[rows, k + 1]
        accel_next[:, 0] = self.leader_accel[rows, k + 1]
        return command, speed_next, accel_next, safety_delta

    def _dynamics_numba(self, command_mps2: np.ndarray):
        """_dynamics in one compiled call (dct.platoon.numba_kernels.dynamics_step): the same numbers."""
        c = self._consts
        u = np.asarray(command_mps2)
        clip_here = u.dtype == np.float64 and u.shape == (self.E, self.N - 1)
        if not clip_here:  # float32 or broadcast commands: clipped as the reference does, in their own dtype
            u = np.broadcast_to(np.clip(u, c.accel_min_mps2, c.accel_max_mps2), (self.E, self.N - 1)).astype(float)
        # the state the command was decided on (only read with the safety layer on; before any reset: none)
        obs = self._last_obs
        seen = (self.position, self.speed, self.speed, self.accel) if obs is None else (
            obs.radar_gap_m, obs.radar_rel_speed_mps, obs.speed_mps, obs.accel_mps2)
        command, speed_next, accel_next, delta = self._fast.dynamics_step(
            u, clip_here, self.leader_speed, self.leader_accel, self.step_in_episode, self.speed, self.accel,
            self.tau_s, c.safety_on, *seen, *c.dynamics,
        )
        return command, speed_next, accel_next, (delta if c.safety_on else None)

    def _apply_safety(self, command: np.ndarray) -> np.ndarray:
        """Cap the followers' commands in place (every controller, every backend); (E, N) change, NaN at the leader.

        Uses what each vehicle senses itself at the decision instant (the observation the command was
        decided on): radar gap and relative speed, own speed and acceleration; never the channel.
        """
        obs = self._last_obs
        safe, delta = filter_command(
            command[:, 1:], obs.radar_gap_m[:, 1:], obs.radar_rel_speed_mps[:, 1:], obs.speed_mps[:, 1:],
            obs.accel_mps2[:, 1:], self.cfg, self.recipe.safety,
            None if self.cfg.tau_range_s is None else self.tau_s[:, 1:],
        )
        command[:, 1:] = safe
        return np.concatenate([np.full((self.E, 1), np.nan), delta], axis=1)

    def _transmit(self):
        # only the cv2x model has interferers; skip collecting background traffic otherwise
        background = self.sim.background() if self.recipe.channel.model == "cv2x" else None
        return self.channel.transmit(self.tick, self.position, background)

    def _black_out(self, tx):
        """tx with nothing delivered in the envs whose episode is inside its blackout window now.

        Deterministic (it draws nothing), and tx itself when no env is dark, so episodes without a
        window see the channel exactly as they would without the blackout mix."""
        if not self._any_window:  # [first, end) empty in every env: nobody is dark, whatever the step
            return tx
        dark = (self._dark_first <= self.step_in_episode) & (self.step_in_episode < self._dark_end)
        if not dark.any():
            return tx
        # a vehicle still has its own state: the diagonal stays delivered (Transmission's contract)
        rows = dark[:, None, None] & off_diagonal(self.E, self.N)
        return type(tx)(delivered=tx.delivered & ~rows, delay_ms=np.where(rows, np.nan, tx.delay_ms),
                        sinr_db=tx.sinr_db)

    def _broadcast(self, tx, seen=None) -> Observation:
        """Every vehicle broadcasts X_j = {p, v, acc, t} of the current tick with the channel outcome tx;
        the observation that follows, logging the drops / SINR of `seen` (default tx)."""
        held, age_ms, available = self.mailbox.post_read(
            self.tick, self.position, self.speed, self.accel, self.tick * self.cfg.dt_s, tx)
        return self._observe(tx if seen is None else seen, held, age_ms, available)

    def _observe(self, tx, held: np.ndarray, age_ms: np.ndarray, available: np.ndarray) -> Observation:
        """What every vehicle knows now; remembers the drops / SINR behind it for the next step's log."""
        if self._fast is None:
            dropped = ~tx.delivered.astype(bool)
            dropped[:, np.arange(self.N), np.arange(self.N)] = False
            gap, _, rel_speed = tracking_errors(self.position, self.speed, self.cfg)
            position, speed, accel, command = self.position.copy(), self.speed.copy(), self.accel.copy(), \
                self.command.copy()
        else:
            state, dropped = self._fast.observe_state(
                self.position, self.speed, self.accel, self.command, np.asarray(tx.delivered, dtype=bool),
                *self._consts.radar)
            position, speed, accel, command, gap, rel_speed = state  # views of one array, disjoint
        self._obs_drop, self._obs_sinr = dropped, tx.sinr_db
        obs = Observation(
            step=self.step_in_episode.copy(),
            position_m=position,
            speed_mps=speed,
            accel_mps2=accel,
            last_command_mps2=command,
            radar_gap_m=gap,
            radar_rel_speed_mps=rel_speed,
            held=held,
            age_ms=age_ms,
            available=available,
        )
        self._last_obs = obs
        return obs

    def close(self) -> None:
        self.sim.close()
