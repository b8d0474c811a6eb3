"""SUMO backend through libsumo (the only module importing it): E platoons on parallel roads of one SUMO run."""

from __future__ import annotations

import atexit
import contextlib
import math
from collections import deque
from pathlib import Path

import numpy as np

from dct.core import seeding
from dct.core.errors import RecipeError, SimCrashed
from dct.sim.base import Background
from dct.sim.sumo_net import (
    BACKGROUND_TYPE,
    PLATOON_TYPE,
    RoadLayout,
    TrafficSpec,
    build_network,
    refuse_overfull_background,
    sumo_binary,
)

try:
    import libsumo
    from libsumo import FatalTraCIError, TraCIException
except ImportError as _exc:  # pragma: no cover - libsumo is a hard dependency
    raise SimCrashed(f"the SUMO backend needs libsumo (pip install libsumo): {_exc}") from None

SUMO_ERRORS = (TraCIException, FatalTraCIError)
INSERT_SPACING_M = 1.0  # bumper gap of the parking slots platoon vehicles are inserted at before reset

_ACTIVE: SumoSimulator | None = None  # libsumo holds one simulation per process
_ZERO_AT_MOST = (0.0).__le__  # v -> 0.0 <= v: False for a negative speed and for NaN


def _close_active_at_exit() -> None:
    if _ACTIVE is not None:
        _ACTIVE.close()


atexit.register(_close_active_at_exit)


class SumoSimulator:
    """E platoons of N vehicles, each on its own straight road of one SUMO run, driven by setSpeed.

    Every platoon vehicle has speed mode 0 and lane-change mode 0, so SUMO applies the commanded speed
    as it is and its Euler step advances the lane position by exactly dt * v': positions agree with the
    numpy twin to round-off. The env coordinate x is the lane position of the vehicle's front bumper.
    SUMO's collision detection (no teleporting, action warn) is the safety oracle. Background traffic on
    the neighbouring lanes of each road follows SUMO's own car-following model and is reported by
    `background()` for the cv2x channel. `reset` moves the vehicles of the chosen envs in the running
    simulation (no restart, no extra simulation step), so partial resets leave the other envs untouched.

    Keyword arguments not (yet) in the recipe: fcd_path writes SUMO's floating-car data there;
    lane_width_m (default: the cv2x model's lane width) and road_spacing_m shape the network;
    cache_dir overrides where the generated network is kept.
    """

    def __init__(
        self, recipe, n_envs: int, seed: int, *, fcd_path: str | Path | None = None,
        lane_width_m: float | None = None, road_spacing_m: float = 50.0, cache_dir: str | Path | None = None,
    ):
        global _ACTIVE
        self.cfg = recipe.platoon
        self.E, self.N = int(n_envs), self.cfg.n_vehicles
        self.seed = int(seed)
        self.sumo_seed = seeding.stream_seed(self.seed, "sumo") % (2**31 - 1)
        self._closed_reason: str | None = None
        self.command: list[str] = []
        dt_ms = self.cfg.dt_s * 1000.0
        if abs(dt_ms - round(dt_ms)) > 1e-9:
            raise RecipeError(f"platoon.dt_s: SUMO steps in whole milliseconds, got {self.cfg.dt_s} s")
        sumo_cfg, traffic = recipe.sim.sumo, recipe.sim.background
        self.bg_enabled = traffic.in_sumo and traffic.per_km > 0 and traffic.lanes > 0
        width = recipe.channel.cv2x.lane_width_m if lane_width_m is None else lane_width_m
        self.layout = RoadLayout(
            n_roads=self.E, road_length_m=float(recipe.sim.road_length_m),
            background_lanes=traffic.lanes if self.bg_enabled else 0,
            lane_width_m=float(width), road_spacing_m=float(road_spacing_m),
        )
        self.traffic = TrafficSpec(
            vehicle_length_m=self.cfg.length_m,
            background_per_km=traffic.per_km if self.bg_enabled else 0.0,
            background_speed_mps=traffic.speed_mps,
        )
        refuse_overfull_background(self.traffic.background_per_km, self.traffic)
        if self.N * (self.cfg.length_m + INSERT_SPACING_M) > self.layout.road_length_m:
            raise RecipeError(f"sim.road_length_m: {self.layout.road_length_m:.0f} m cannot hold {self.N} vehicles")
        files = build_network(self.layout, self.traffic, None if cache_dir is None else Path(cache_dir))
        self.command = [
            str(sumo_binary()), "-n", str(files.net), "-r", str(files.routes),
            "--step-length", f"{self.cfg.dt_s:.6f}",
            "--seed", str(self.sumo_seed),
            "--collision.action", "warn",
            "--collision.mingap-factor", "1",
            "--collision.check-junctions", "true",
            "--time-to-teleport", "-1",
            "--step-method.ballistic", "false",
            "--no-step-log", "true",
            "--no-warnings", "true",
            "--duration-log.disable", "true",
        ]
        if fcd_path is not None:
            self.command += ["--fcd-output", str(fcd_path)]
        self.command += list(sumo_cfg.extra_args)

        self.ids = [[f"p{e}.{i}" for i in range(self.N)] for e in range(self.E)]
        self._flat_ids = [vid for row in self.ids for vid in row]
        self._env_of = {vid: e for e, row in enumerate(self.ids) for vid in row}
        self._lane_ids = [self.layout.platoon_lane_id(e) for e in range(self.E)]
        self.position_m = np.zeros((self.E, self.N))
        self._steps = 0
        self._bg_steps = -1
        self._init_background_slots(traffic)

        if _ACTIVE is not None:
            _ACTIVE._shutdown("another SumoSimulator started in this process (libsumo runs one at a time)")
        elif libsumo.simulation.isLoaded():
            raise SimCrashed(
                "libsumo already runs a simulation in this process that dct did not start; close it first",
                command=self.command, seed=self.seed,
            )
        try:
            libsumo.start(self.command)
        except SUMO_ERRORS as exc:
            raise SimCrashed(f"SUMO failed to start: {exc}", command=self.command, seed=self.seed) from None
        _ACTIVE = self
        try:
            self._populate()
        except SimCrashed:
            self.close()
            raise
        except SUMO_ERRORS as exc:
            self.close()
            raise SimCrashed(f"SUMO failed to set up the roads: {exc}", command=self.command, seed=self.seed) from None

    # ------------------------------------------------------------------ setup
    def _init_background_slots(self, traffic) -> None:
        expected = traffic.per_km * self.layout.road_length_m / 1000.0 * self.layout.background_lanes
        capacity = int(math.ceil(1.5 * expected)) + 8 if self.bg_enabled else 0
        self._bg_x = np.zeros((self.E, capacity))
        self._bg_y = np.zeros((self.E, capacity))
        self._bg_valid = np.zeros((self.E, capacity), dtype=bool)
        self._bg_slot: dict[str, tuple[int, int]] = {}
        self._bg_index: tuple[list[str], np.ndarray] | None = None  # _bg_ids' cache; None: stale
        self._bg_free: list[list[int]] = [list(range(capacity - 1, -1, -1)) for _ in range(self.E)]
        self._lane_offset_m = np.array([self.layout.lane_offset_m(k) for k in range(self.layout.n_lanes)])
        # the platoon lane is closed to background traffic, so it can change lanes only within one side
        left = self.layout.n_lanes - 1 - self.layout.platoon_lane
        self._bg_can_change_lane = max(self.layout.platoon_lane, left) >= 2

    def _populate(self) -> None:
        """Insert the platoon vehicles in parking slots (reset moves them) and the initial background."""
        length, road = self.cfg.length_m, self.layout
        for e in range(self.E):
            for i, vid in enumerate(self.ids[e]):
                libsumo.vehicle.add(
                    vid, road.route_id(e), typeID=PLATOON_TYPE, depart="now", departLane=str(road.platoon_lane),
                    departPos=f"{(self.N - i) * (length + INSERT_SPACING_M):.6f}", departSpeed="0",
                )
        if self.bg_enabled:
            self._add_initial_background()
        libsumo.simulationStep()
        present = set(libsumo.vehicle.getIDList())
        missing = [vid for vid in self._flat_ids if vid not in present]
        if missing:
            raise SimCrashed(
                f"SUMO did not insert platoon vehicles {missing[:3]}", command=self.command, seed=self.seed
            )
        for vid in self._flat_ids:
            libsumo.vehicle.setSpeedMode(vid, 0)
            libsumo.vehicle.setLaneChangeMode(vid, 0)
        self._track_background()
        self._read_platoon()

    def _add_initial_background(self) -> None:
        """Background vehicles spread over each road at the recipe's density (later ones flow in at the start)."""
        rng = seeding.rng(self.seed, "sumo", 1)
        road = self.layout
        per_lane = int(round(self.traffic.background_per_km * road.road_length_m / 1000.0))
        if per_lane == 0:
            return
        spacing_m = road.road_length_m / per_lane
        standstill_m = self.traffic.background_length_m + self.traffic.background_min_gap_m
        jitter = min(0.25, max(0.0, 0.5 * (1.0 - standstill_m / spacing_m)))  # of a spacing, each way
        for e in range(self.E):
            for k in road.background_lane_indices:
                # evenly spaced with jitter: random, yet always at least a standstill gap apart, so each one
                # inserts at once. Front first: SUMO then fits each one's speed to the vehicle ahead, where
                # inserting from the back must leave a newcomer the gap its follower needs at full speed,
                # and at a dense lane's spacing that fails and stalls every later insertion on the road
                x = (np.arange(per_lane) + 0.5 + rng.uniform(-jitter, jitter, per_lane)) * spacing_m
                for j, pos in reversed(list(enumerate(x))):
                    libsumo.vehicle.add(
                        f"bg{e}_{k}.init{j}", road.route_id(e), typeID=BACKGROUND_TYPE, depart="now",
                        departLane=str(k), departPos=f"{pos:.3f}", departSpeed="max",
                    )

    # ------------------------------------------------------------------ simulator protocol
    def reset(self, env_mask: np.ndarray, position_m: np.ndarray, speed_mps: np.ndarray) -> None:
        self._check_open()
        envs = np.flatnonzero(np.asarray(env_mask, dtype=bool))
        position_m = np.asarray(position_m, dtype=float)
        if envs.size == 0:
            return
        chosen = position_m[envs]
        if chosen.min() < 0 or chosen.max() > self.layout.road_length_m:
            raise SimCrashed(
                f"platoon positions {chosen.min():.1f}..{chosen.max():.1f} m leave the "
                f"{self.layout.road_length_m:.0f} m road (sim.road_length_m)", command=self.command, seed=self.seed,
            )
        try:
            for e in envs.tolist():
                lane = self._lane_ids[e]
                for vid, pos in zip(self.ids[e], position_m[e].tolist(), strict=True):
                    libsumo.vehicle.moveTo(vid, lane, pos)
        except SUMO_ERRORS as exc:
            raise self._crash("reset", exc) from None
        # the speeds need not reach SUMO: the next step's setSpeed (speed mode 0) replaces them anyway;
        # a new array, as every step makes one: step hands its positions out without a copy
        placed = self.position_m.copy()
        placed[envs] = position_m[envs]
        self.position_m = placed

    def step(self, speed_next_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # the Python around SUMO's own step is most of this call's cost at a few platoons (E = 1: twelve
        # libsumo calls): the checks read the flat list the setSpeed loop needs anyway
        if self._closed_reason is not None or _ACTIVE is not self:
            self._check_open()
        speed = np.asarray(speed_next_mps, dtype=float)
        if speed.shape != (self.E, self.N):
            raise SimCrashed(f"speeds of shape {speed.shape}, expected {(self.E, self.N)}", self.command, self.seed)
        flat = speed.ravel().tolist()
        # setSpeed(<0) would hand the vehicle back to SUMO's car-following; 0.0 <= NaN is False too
        if not all(map(_ZERO_AT_MOST, flat)):
            raise SimCrashed(f"negative or NaN speed commanded: {speed.min()}", self.command, self.seed)
        try:
            deque(map(libsumo.vehicle.setSpeed, self._flat_ids, flat), maxlen=0)
            libsumo.simulationStep()
            collisions = libsumo.simulation.getCollisions()
            if self.bg_enabled:
                self._track_background()
        except SUMO_ERRORS as exc:
            raise self._crash("step", exc) from None
        self._steps += 1
        self._read_platoon()
        hit = np.zeros(self.E, dtype=bool)
        if collisions:
            env_of = self._env_of
            for c in collisions:
                for vid in (c.collider, c.victim):
                    e = env_of.get(vid)
                    if e is not None:
                        hit[e] = True
        return self.position_m, hit  # _read_platoon's new array, never written after

    def background(self) -> Background | None:
        if not self.bg_enabled:
            return None
        self._check_open()
        if self._bg_steps != self._steps:
            try:
                self._read_background()
            except SUMO_ERRORS as exc:
                raise self._crash("reading background traffic", exc) from None
            self._bg_steps = self._steps
        return Background(x_m=self._bg_x.copy(), y_m=self._bg_y.copy(), valid=self._bg_valid.copy())

    def close(self) -> None:
        self._shutdown("closed")

    def __enter__(self) -> SumoSimulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    @property
    def is_open(self) -> bool:
        return self._closed_reason is None and _ACTIVE is self

    def _check_open(self) -> None:
        if not self.is_open:
            reason = self._closed_reason or "never started"
            raise SimCrashed(f"the SUMO simulation is not running ({reason})", self.command, self.seed)

    def _shutdown(self, reason: str) -> None:
        global _ACTIVE
        if self._closed_reason is None:
            self._closed_reason = reason
        if _ACTIVE is self:
            _ACTIVE = None
            # a fatal error may already have closed SUMO: then there is nothing left to release
            with contextlib.suppress(*SUMO_ERRORS):
                libsumo.close()

    def _crash(self, what: str, exc: Exception) -> SimCrashed:
        if isinstance(exc, FatalTraCIError):
            self._shutdown(f"fatal SUMO error in {what}")
        return SimCrashed(f"SUMO failed in {what}: {exc}", command=self.command, seed=self.seed)

    def _read_platoon(self) -> None:
        """Lane positions of every platoon vehicle after the last step.

        Direct getters, not subscriptions: in libsumo (no socket to save) getLanePosition costs about
        0.6 us a vehicle, while getAllSubscriptionResults builds a dict per vehicle at twice the cost, and
        every subscription adds to each simulationStep (at E = 1: 6 getters 4.5 us, the subscription
        results 8.6 us, simulationStep about 10 us more with the 6 subscribed).
        """
        try:
            flat = list(map(libsumo.vehicle.getLanePosition, self._flat_ids))
        except TraCIException:
            present = set(libsumo.vehicle.getIDList())
            gone = next(vid for vid in self._flat_ids if vid not in present)
            raise SimCrashed(
                f"platoon vehicle {gone} left the road (end of the {self.layout.road_length_m:.0f} m "
                "road reached: sim.road_length_m too short for the leader profile)", self.command, self.seed,
            ) from None
        self.position_m = np.array(flat).reshape(self.E, self.N)

    def reported_speed_mps(self) -> np.ndarray:
        """(E, N) speeds as SUMO reports them now (a check that setSpeed was applied as commanded)."""
        self._check_open()
        try:
            flat = [libsumo.vehicle.getSpeed(vid) for vid in self._flat_ids]
        except SUMO_ERRORS as exc:
            raise self._crash("reading speeds", exc) from None
        return np.array(flat).reshape(self.E, self.N)

    def _read_background(self) -> None:
        """Positions of the tracked background vehicles; lanes too where a side has 2+ lanes to change between.

        One getter call per vehicle is libsumo's price; what this saves is the rest of the loop: the ids
        and their flat slots are lists kept by _track_background, the values land in one fancy-index write
        instead of a 2-d item assignment per vehicle (about half the cost of 150 vehicles at 75 veh/km)."""
        ids, flat = self._bg_ids()
        if not ids:
            return
        self._bg_x.reshape(-1)[flat] = list(map(libsumo.vehicle.getLanePosition, ids))
        if self._bg_can_change_lane:
            lanes = list(map(libsumo.vehicle.getLaneIndex, ids))
            self._bg_y.reshape(-1)[flat] = self._lane_offset_m[lanes]

    def _bg_ids(self) -> tuple[list[str], np.ndarray]:
        """The tracked background ids and their flat slot indices into the (E, capacity) arrays, in the
        slot dict's order; rebuilt only after a vehicle came, left or the arrays grew."""
        if self._bg_index is None:
            width = self._bg_x.shape[1]
            ids = list(self._bg_slot)
            self._bg_index = ids, np.array([e * width + s for e, s in self._bg_slot.values()], dtype=np.int64)
        return self._bg_index

    def _track_background(self) -> None:
        """Give each background vehicle that entered a fixed slot (the channel keeps its SPS state per slot)."""
        arrived, departed = libsumo.simulation.getArrivedIDList(), libsumo.simulation.getDepartedIDList()
        for vid in arrived:
            slot = self._bg_slot.pop(vid, None)
            if slot is not None:
                e, s = slot
                self._bg_valid[e, s] = False
                self._bg_free[e].append(s)
        for vid in departed:
            if not vid.startswith("bg"):
                continue
            head = vid[2 : vid.index(".")]  # "bg{env}_{lane}.{n}"
            e, lane = (int(part) for part in head.split("_"))
            if not self._bg_free[e]:
                self._grow_background()
            s = self._bg_free[e].pop()
            self._bg_slot[vid] = (e, s)
            self._bg_valid[e, s] = True
            self._bg_y[e, s] = self._lane_offset_m[lane]  # its departure lane; see _read_background
        self._bg_steps = -1
        if arrived or departed:
            self._bg_index = None

    def _grow_background(self) -> None:
        old = self._bg_x.shape[1]
        extra = max(8, old)
        self._bg_x = np.concatenate([self._bg_x, np.zeros((self.E, extra))], axis=1)
        self._bg_y = np.concatenate([self._bg_y, np.zeros((self.E, extra))], axis=1)
        self._bg_valid = np.concatenate([self._bg_valid, np.zeros((self.E, extra), dtype=bool)], axis=1)
        self._bg_index = None  # the flat slots move with the width
        for free in self._bg_free:
            free[:0] = list(range(old + extra - 1, old - 1, -1))
