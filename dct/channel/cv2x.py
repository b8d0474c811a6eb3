"""C-V2X mode-4 link model: positions + shadowing + fading + SPS resources -> SINR -> loss and delay."""

from __future__ import annotations

import numpy as np

from dct.channel.base import Background, Transmission
from dct.channel.cv2x_radio import (
    _DB_TO_NEPER,
    MIN_DISTANCE_M,
    PER_SINR_DB,
    PER_VALUES,
    cochannel_pairs,
    dbm_to_mw,
    half_duplex_blocked,
    interference_mw,
    noise_floor_dbm,
    rayleigh_power_gain,
    receive,
    rx_power_mw,
    shadowing_step,
    sinr_db,
)
from dct.channel.cv2x_sps import SUBFRAME_MS, NumbaSps, Sps
from dct.core.errors import DctError, RecipeError
from dct.core.recipe import BackgroundConfig, Cv2xConfig

BACKGROUND_WINDOW_M = 1000.0  # numpy background lives on a stretch this long centred on the platoon
RBS_PER_MHZ = 5  # LTE: 10 MHz = 50 resource blocks


def lane_offsets_m(lanes: int, lane_width_m: float) -> np.ndarray:
    """Lateral offsets of the neighbouring lanes, both sides alternately: +w, -w, +2w, -2w, ..."""
    k = np.arange(lanes)
    return lane_width_m * (k // 2 + 1) * np.where(k % 2 == 0, 1.0, -1.0)


def unique_ints(values: np.ndarray, bound: int) -> tuple[np.ndarray, np.ndarray]:
    """np.unique(values, return_inverse=True) for integers in [0, bound): a presence table instead of a
    sort, the same (sorted keys, inverse) at a fraction of np.unique's per-call cost."""
    present = np.zeros(bound, dtype=bool)
    present[values] = True
    keys = np.flatnonzero(present)
    return keys, (np.cumsum(present) - 1)[values]


def wrap_into_window(x_m: np.ndarray, centre_m: np.ndarray, window_m: float) -> np.ndarray:
    """Positions folded into [centre - window/2, centre + window/2) (a ring road around the platoon)."""
    rel = x_m - centre_m + 0.5 * window_m
    return x_m - window_m * np.floor(rel / window_m)


class NumpyBackground:
    """Background transmitters of the numpy backend: a density per km on each neighbouring lane.

    Vehicles start uniformly spread over a window centred on the platoon, drive at a constant speed
    and wrap around the window, so the density around the platoon stays constant.
    """

    def __init__(self, traffic: BackgroundConfig, lane_width_m: float, dt_s: float, window_m: float = BACKGROUND_WINDOW_M):
        self.traffic, self.lane_width_m = traffic, lane_width_m
        self.dt_s = dt_s
        self.window_m = window_m
        self.per_lane = int(round(traffic.per_km * window_m / 1000.0))
        self.n_vehicles = self.per_lane * traffic.lanes

    def reset(self, centre_m: np.ndarray, rng: np.random.Generator) -> Background:
        n_envs = centre_m.shape[0]
        offsets = np.repeat(lane_offsets_m(self.traffic.lanes, self.lane_width_m), self.per_lane)
        self._x_m = centre_m[:, None] + rng.uniform(-0.5, 0.5, size=(n_envs, self.n_vehicles)) * self.window_m
        self._y_m = np.broadcast_to(offsets, (n_envs, self.n_vehicles)).copy()
        self._valid = np.ones((n_envs, self.n_vehicles), dtype=bool)
        return Background(x_m=self._x_m, y_m=self._y_m, valid=self._valid)

    def step(self, centre_m: np.ndarray) -> Background:
        moved = self._x_m + self.traffic.speed_mps * self.dt_s
        self._x_m = wrap_into_window(moved, centre_m[:, None], self.window_m)
        return Background(x_m=self._x_m, y_m=self._y_m, valid=self._valid)


class Cv2xChannel:
    """C-V2X mode 4 (3GPP TR 36.885 highway) over E envs of N platoon vehicles plus background traffic.

    Per step: each transmitter (platoon and background) sends on its SPS resource; the packet from
    platoon vehicle s reaches platoon vehicle r with probability 1 - PER(SINR) unless r transmits in
    the same subframe. SINR = signal / (co-channel interference + noise) with path loss, shadowing
    (symmetric per link, AR(1) in travelled distance) and a Rayleigh power gain per packet and link.
    Delay = time from the sample instant (start of the interval) to the end of the reserved subframe
    plus processing. Background comes from `transmit(..., background)` (SUMO; slot k should stay the
    same vehicle while valid) or, when none is given, from a NumpyBackground at the recipe's density.

    Only co-channel transmitters interfere, so background -> platoon links are evaluated only when a
    background vehicle shares a platoon sender's resource. Their shadowing is advanced lazily over
    the distance travelled since the link was last seen, which is exact for an AR(1) process in
    distance and keeps the per-step cost at O(E N^2 + interferers) instead of O(E T N).
    """

    def __init__(
        self, cfg: Cv2xConfig, dt_s: float, background: BackgroundConfig | None = None,
        background_window_m: float = BACKGROUND_WINDOW_M, kernel: str = "numpy",
    ):
        if cfg.subchannels * cfg.rbs_per_subchannel > cfg.bandwidth_mhz * RBS_PER_MHZ:
            raise RecipeError(
                f"channel.cv2x: {cfg.subchannels} subchannels x {cfg.rbs_per_subchannel} RBs exceed the "
                f"{cfg.bandwidth_mhz:g} MHz channel ({cfg.bandwidth_mhz * RBS_PER_MHZ:g} RBs)"
            )
        if cfg.reselection_max < cfg.reselection_min:
            raise RecipeError("channel.cv2x: reselection_max must be >= reselection_min")
        self.cfg = cfg
        self.dt_s = dt_s
        self.noise_dbm = noise_floor_dbm(cfg.rbs_per_subchannel, cfg.noise_figure_db)
        self._noise_mw = float(dbm_to_mw(self.noise_dbm))
        self._radio = dict(
            tx_power_dbm=cfg.tx_power_dbm, antenna_gain_db=cfg.antenna_gain_db,
            a0_db=cfg.pathloss_a0_db, exponent=cfg.pathloss_exponent,
        )
        self.sps = NumbaSps(cfg) if kernel == "numba" else Sps(cfg)
        traffic = BackgroundConfig() if background is None else background
        self.numpy_background = NumpyBackground(traffic, cfg.lane_width_m, dt_s, background_window_m)
        self._kernels = None  # kernel numpy: the reference _links; numba: dct.channel.numba_kernels
        if kernel == "numba":
            from dct.channel import numba_kernels  # numba is optional: imported only when this kernel runs

            self._kernels = numba_kernels
            self._boxed = numba_kernels.BoxedStream()  # the stream as the kernels take it
            self._no_centre = np.empty(0)
            # rx_power_mw's Tx power + both antenna gains - A0, in its order of operations
            self._budget0_db = cfg.tx_power_dbm + 2.0 * cfg.antenna_gain_db - cfg.pathloss_a0_db

    # ------------------------------------------------------------------ episode
    def reset(self, n_envs: int, n_vehicles: int, rng: np.random.Generator) -> None:
        self._rng = rng
        self.n_envs, self.n_vehicles = n_envs, n_vehicles
        self._scene: Background | None = None  # numpy background, drawn at the first transmit
        self._prev_x_m: np.ndarray | None = None  # (E, T) transmitter positions of the last step
        self._idx = np.arange(n_vehicles)
        self._upper = np.triu(np.ones((n_vehicles, n_vehicles)), 1)

    def _start_scene(self, tx_x_m: np.ndarray, tx_y_m: np.ndarray, active: np.ndarray) -> None:
        """Fresh channel state for a scene of T transmitters: shadowing and SPS reservations."""
        n_envs, n_tx = tx_x_m.shape
        n = self.n_vehicles
        self.shadow_pp_db = self.cfg.shadowing_std_db * self._symmetric_normals()
        self._odometer_m = np.zeros((n_envs, n_tx))  # distance each transmitter travelled this scene
        self._shadow_bg_db = np.zeros((n_envs, n_tx - n, n))
        self._seen_at_m = np.full((n_envs, n_tx - n, n), -np.inf)  # link odometer at its last update
        self.sps.reset(n_envs, n_tx)
        self.sps.initial_allocation(active, tx_x_m, tx_y_m, self._rng)

    def _resize_background(self, tx_x_m: np.ndarray, tx_y_m: np.ndarray) -> None:
        """The number of background slots changed: keep the platoon's state, start every slot afresh."""
        n, n_tx = self.n_vehicles, tx_x_m.shape[1]
        n_envs, n_bg = self.n_envs, n_tx - n

        def keep_platoon(old: np.ndarray, fill: float) -> np.ndarray:
            return np.concatenate([old[:, :n], np.full((n_envs, n_bg), fill, dtype=old.dtype)], axis=1)

        self._odometer_m = keep_platoon(self._odometer_m, 0.0)
        self._shadow_bg_db = np.zeros((n_envs, n_bg, n))
        self._seen_at_m = np.full((n_envs, n_bg, n), -np.inf)
        self.sps.resource = keep_platoon(self.sps.resource, -1)
        self.sps.counter = keep_platoon(self.sps.counter, 0)
        self.sps.reset_offsets()
        # As if every background slot had been empty and at its current place last step.
        self._prev_x_m = np.concatenate([self._prev_x_m[:, :n], tx_x_m[:, n:]], axis=1)
        self._prev_y_m = np.concatenate([self._prev_y_m[:, :n], tx_y_m[:, n:]], axis=1)
        self._prev_active = keep_platoon(self._prev_active, False)

    def _stack_lateral(self, background: Background) -> tuple[np.ndarray, np.ndarray]:
        """(E, T) lateral offsets and activity of platoon (lane 0, always on) followed by background."""
        on = np.ones((self.n_envs, self.n_vehicles), dtype=bool)
        return (
            np.concatenate([np.zeros((self.n_envs, self.n_vehicles)), background.y_m], axis=1),
            np.concatenate([on, background.valid.astype(bool)], axis=1),
        )

    def _symmetric_normals(self) -> np.ndarray:
        """(E, N, N) standard normals, symmetric: a platoon link is reciprocal."""
        upper = self._rng.standard_normal((self.n_envs, self.n_vehicles, self.n_vehicles)) * self._upper
        return upper + upper.transpose(0, 2, 1)

    def _follow_scene(self, tx_x_m: np.ndarray, tx_y_m: np.ndarray, active: np.ndarray) -> None:
        """Advance odometers and platoon shadowing; vehicles that appeared or left change slots."""
        n, cfg = self.n_vehicles, self.cfg
        travelled_m = np.hypot(tx_x_m - self._prev_x_m, tx_y_m - self._prev_y_m)  # a wrap decorrelates
        self._odometer_m += travelled_m
        link_travel_m = 0.5 * (travelled_m[:, :n, None] + travelled_m[:, None, :n])
        self.shadow_pp_db = shadowing_step(
            self.shadow_pp_db, link_travel_m, cfg.shadowing_std_db, cfg.shadowing_decorrelation_m,
            self._symmetric_normals(),
        )
        if active is self._prev_active:  # the numpy scene: nobody comes or goes
            return
        appeared = active & ~self._prev_active
        left = self._prev_active & ~active
        if appeared.any() or left.any():
            self.sps.release(left)
            self._seen_at_m[appeared[:, n:]] = -np.inf  # a new vehicle: independent shadowing
            self.sps.select(appeared, tx_x_m, tx_y_m, self._rng)

    def _background_rx_mw(
        self, env: np.ndarray, b: np.ndarray, tx_x_m: np.ndarray, tx_y_m: np.ndarray, position_m: np.ndarray
    ) -> np.ndarray:
        """(P, N) power of background transmitters (env, b) (unique pairs) at every platoon receiver."""
        cfg, n = self.cfg, self.n_vehicles
        link_odo_m = 0.5 * (self._odometer_m[env, n + b][:, None] + self._odometer_m[env, :n])
        shadow_db = shadowing_step(
            self._shadow_bg_db[env, b], link_odo_m - self._seen_at_m[env, b], cfg.shadowing_std_db,
            cfg.shadowing_decorrelation_m, self._rng.standard_normal(link_odo_m.shape),
        )
        self._shadow_bg_db[env, b] = shadow_db
        self._seen_at_m[env, b] = link_odo_m
        dist_m = np.hypot(tx_x_m[env, n + b][:, None] - position_m[env], tx_y_m[env, n + b][:, None])
        fading = rayleigh_power_gain(dist_m.shape, self._rng)
        return rx_power_mw(dist_m, shadow_db, fading, **self._radio)

    def _links(
        self, position_m: np.ndarray, tx_x_m: np.ndarray, tx_y_m: np.ndarray, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(delivered, delay_ms, sinr_db), each (E, N, N), of this step's platoon links: the numpy reference."""
        cfg, n, rng, idx = self.cfg, self.n_vehicles, self._rng, self._idx
        # Platoon -> platoon signal power, (E, N, N) [sender][receiver].
        dist_m = np.abs(position_m[:, :, None] - position_m[:, None, :])
        fading = rayleigh_power_gain(dist_m.shape, rng)
        signal_mw = rx_power_mw(dist_m, self.shadow_pp_db, fading, **self._radio)
        signal_mw[:, idx, idx] = 0.0

        resource = self.sps.resource
        interference = 0.0
        env, sender, k = cochannel_pairs(resource, active & (resource >= 0), n)
        if env.size:
            # One power row per interfering transmitter, shared by every sender it collides with.
            keys, inverse = unique_ints(env * tx_x_m.shape[1] + k, self.n_envs * tx_x_m.shape[1])
            u_env, u_k = np.divmod(keys, tx_x_m.shape[1])
            rows = np.empty((keys.size, n))
            own = u_k < n
            rows[own] = signal_mw[u_env[own], u_k[own]]
            if not own.all():
                rows[~own] = self._background_rx_mw(u_env[~own], u_k[~own] - n, tx_x_m, tx_y_m, position_m)
            interference = interference_mw(env, sender, rows[inverse], self.n_envs, n)
        sinr = sinr_db(signal_mw, interference, self._noise_mw)

        subframe = resource[:, :n] // self.sps.n_subchannels  # platoon members always hold one
        delivered = receive(sinr, half_duplex_blocked(subframe, n), rng.random(sinr.shape))
        delivered[:, idx, idx] = True
        sent_ms = (subframe[:, :, None] + 1) * SUBFRAME_MS + cfg.processing_ms  # (E, N, 1)
        delay_ms = np.where(delivered, sent_ms, np.nan)
        delay_ms[:, idx, idx] = 0.0
        sinr[:, idx, idx] = np.nan
        return delivered, delay_ms, sinr

    def _links_numba(
        self, position_m: np.ndarray, tx_x_m: np.ndarray, tx_y_m: np.ndarray, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """_links and then sps.advance in one compiled call (numba_kernels.links_and_sps): the same draws in the
        same order, the same numbers."""
        cfg, sps, radio = self.cfg, self.sps, self._radio
        out = self._kernels.links_and_sps(
            self._boxed(self._rng), position_m, tx_x_m, tx_y_m, np.ascontiguousarray(active, dtype=bool),
            self.shadow_pp_db, self._odometer_m, self._shadow_bg_db, self._seen_at_m, sps.resource, sps.counter,
            sps.n_subchannels, cfg.shadowing_std_db, cfg.shadowing_decorrelation_m, self._budget0_db, _DB_TO_NEPER,
            radio["exponent"], MIN_DISTANCE_M, self._noise_mw, PER_SINR_DB, PER_VALUES, cfg.processing_ms,
            SUBFRAME_MS, sps.n_resources, sps.n_cand, cfg.keep_probability, cfg.reselection_min,
            cfg.reselection_max,
        )
        sps.settle(*out[3:], tx_x_m, tx_y_m, self._rng)
        return out[:3]

    def _transmit_fused(self, position_m: np.ndarray) -> Transmission:
        """transmit of a running numpy-background scene as one compiled call (numba_kernels.cv2x_step): the
        background's motion, the scene's shadowing, the links and SPS, the same draws in the same order."""
        cfg, bg, sps, radio = self.cfg, self.numpy_background, self.sps, self._radio
        # the kernel takes the platoon's mean position itself, in np.mean's order, from short contiguous rows
        own_centre = position_m.flags.c_contiguous and position_m.shape[1] <= self._kernels.PAIRWISE_BLOCK
        centre_m = self._no_centre if own_centre else position_m.mean(axis=1)
        out = self._kernels.cv2x_step(
            self._boxed(self._rng), position_m, centre_m, bg._x_m, bg.traffic.speed_mps * bg.dt_s, bg.window_m, self._scene_y_m,
            self._prev_x_m, self._prev_y_m, self._scene_active, self._upper, self._odometer_m, self.shadow_pp_db,
            self._shadow_bg_db, self._seen_at_m, sps.resource, sps.counter, sps.n_subchannels,
            cfg.shadowing_std_db, cfg.shadowing_decorrelation_m, self._budget0_db, _DB_TO_NEPER, radio["exponent"],
            MIN_DISTANCE_M, self._noise_mw, PER_SINR_DB, PER_VALUES, cfg.processing_ms, SUBFRAME_MS,
            sps.n_resources, sps.n_cand, cfg.keep_probability, cfg.reselection_min, cfg.reselection_max,
        )
        tx_x_m, bg._x_m, self.shadow_pp_db, delivered, delay_ms, sinr = out[:6]
        self._scene = Background(x_m=bg._x_m, y_m=bg._y_m, valid=bg._valid)
        sps.settle(*out[6:], tx_x_m, self._scene_y_m, self._rng)
        self._prev_x_m = tx_x_m
        return Transmission(delivered=delivered, delay_ms=delay_ms, sinr_db=sinr)

    # ------------------------------------------------------------------ step
    def transmit(
        self, step: int, position_m: np.ndarray, background: Background | None = None
    ) -> Transmission:
        n, rng = self.n_vehicles, self._rng
        if position_m.shape != (self.n_envs, n):
            raise DctError(f"cv2x: positions of shape {position_m.shape}, expected {(self.n_envs, n)}")
        if self._kernels is not None and background is None and self._prev_x_m is not None:
            return self._transmit_fused(position_m)
        if background is None:
            centre_m = position_m.mean(axis=1)
            if self._scene is None:
                self._scene = self.numpy_background.reset(centre_m, rng)
                self._scene_y_m, self._scene_active = self._stack_lateral(self._scene)
            else:
                self._scene = self.numpy_background.step(centre_m)
            background = self._scene
            tx_y_m, active = self._scene_y_m, self._scene_active  # numpy lanes and slots never change
        else:
            tx_y_m, active = self._stack_lateral(background)
        tx_x_m = np.concatenate([position_m, background.x_m], axis=1)

        if self._prev_x_m is None:
            self._start_scene(tx_x_m, tx_y_m, active)
        else:
            if self._prev_x_m.shape != tx_x_m.shape:
                self._resize_background(tx_x_m, tx_y_m)
            self._follow_scene(tx_x_m, tx_y_m, active)

        if self._kernels is None:
            delivered, delay_ms, sinr = self._links(position_m, tx_x_m, tx_y_m, active)
            self.sps.advance(active, tx_x_m, tx_y_m, rng)
        else:  # SPS advances inside the same compiled call
            delivered, delay_ms, sinr = self._links_numba(position_m, tx_x_m, tx_y_m, active)
        self._prev_x_m, self._prev_y_m, self._prev_active = tx_x_m, tx_y_m, active
        return Transmission(delivered=delivered, delay_ms=delay_ms, sinr_db=sinr)
