"""C-V2X mode-4 semi-persistent scheduling: reservations, reselection counters, sensing-based choice."""

from __future__ import annotations

import math

import numpy as np

from dct.channel.cv2x_radio import rx_power_mw
from dct.core.recipe import Cv2xConfig

SUBFRAME_MS = 1.0  # LTE subframe


def draw_counters(size: int | tuple[int, ...], low: int, high: int, rng: np.random.Generator) -> np.ndarray:
    """Reselection counters, uniform on the integers low..high inclusive."""
    # floor of a scaled uniform: the same law as rng.integers at a quarter of its call overhead
    return low + (rng.random(size) * (high - low + 1)).astype(np.int64)


def choose_by_sensing(energy_mw: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """For each row of (R, K) sensed energies, a resource drawn uniformly among the `fraction` least used.

    Ties (typically unused resources at zero energy) are broken at random, so an idle channel yields a
    uniform choice.
    """
    n_rows, n_res = energy_mw.shape
    n_cand = max(1, math.ceil(fraction * n_res))
    u = rng.random(energy_mw.shape)
    # Random tie-break that cannot reorder distinct energies: zeros get -u, positives a 1e-9 relative nudge.
    key = np.where(energy_mw > 0, energy_mw * (1.0 + 1e-9 * u), -u)
    least = np.argpartition(key, n_cand - 1, axis=1)[:, :n_cand]
    return least[np.arange(n_rows), rng.integers(0, n_cand, size=n_rows)]


def sensed_energy_mw(
    x_m: np.ndarray, y_m: np.ndarray, resource: np.ndarray, env: np.ndarray, tx: np.ndarray,
    n_resources: int, cfg: Cv2xConfig,
) -> np.ndarray:
    """(R, K) energy each sensing transmitter (env[i], tx[i]) measures per resource in the last interval.

    x_m, y_m, resource: (E, T) positions and current reservations (-1: none) of all transmitters.
    The measurement uses mean path loss only: shadowing and fast fading average out over a sensing
    window, and background-to-background shadowing is not tracked.
    """
    n_rows = env.shape[0]
    dist_m = np.hypot(x_m[env] - x_m[env, tx][:, None], y_m[env] - y_m[env, tx][:, None])  # (R, T)
    power = rx_power_mw(
        dist_m, 0.0, 1.0, cfg.tx_power_dbm, cfg.antenna_gain_db, cfg.pathloss_a0_db, cfg.pathloss_exponent
    )
    res = resource[env]  # (R, T)
    heard = res >= 0
    heard[np.arange(n_rows), tx] = False  # a transmitter does not sense itself
    flat = (np.arange(n_rows)[:, None] * n_resources + res)[heard]
    energy = np.bincount(flat, weights=power[heard], minlength=n_rows * n_resources)
    return energy.reshape(n_rows, n_resources)


class Sps:
    """Reservations of E x T transmitters on a grid of subframes x subchannels repeating every interval.

    `resource` = subframe * subchannels + subchannel, -1 for a slot that does not transmit.
    After each transmission the counter drops by one; at zero the transmitter keeps its resource with
    `keep_probability` (fresh counter) or reselects by sensing. Choices made in the same step do not
    see each other (each senses the reservations of the last interval), which is how concurrent
    reselections collide in real mode 4.
    """

    def __init__(self, cfg: Cv2xConfig):
        self.cfg = cfg
        self.n_subframes = max(1, int(round(cfg.interval_ms / SUBFRAME_MS)))
        self.n_subchannels = cfg.subchannels
        self.n_resources = self.n_subframes * self.n_subchannels

    def reset(self, n_envs: int, n_tx: int) -> None:
        self.resource = np.full((n_envs, n_tx), -1, dtype=np.int64)
        self.counter = np.zeros((n_envs, n_tx), dtype=np.int64)
        self.reset_offsets()

    def reset_offsets(self) -> None:
        """Recompute index helpers after `resource` changed shape."""
        self._row_offset = np.arange(self.resource.shape[0])[:, None] * self.n_resources

    @property
    def subframe(self) -> np.ndarray:
        """(E, T) subframe index 0..n_subframes-1 (-1: not transmitting)."""
        return np.where(self.resource >= 0, self.resource // self.n_subchannels, -1)

    @property
    def subchannel(self) -> np.ndarray:
        return np.where(self.resource >= 0, self.resource % self.n_subchannels, -1)

    def select(self, mask: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, rng: np.random.Generator) -> None:
        """The transmitters in `mask` (E, T) choose a resource by sensing and draw a fresh counter."""
        env, tx = np.nonzero(mask)
        if env.size == 0:
            return
        self.resource[env, tx] = self._choose(env, tx, x_m, y_m, rng)
        self.counter[env, tx] = draw_counters(env.size, self.cfg.reselection_min, self.cfg.reselection_max, rng)

    def _choose(
        self, env: np.ndarray, tx: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """Sensing-based choice for the transmitters (env, tx), seeing the reservations of the last interval.

        Every transmitter in a scene is heard (received power > 0), so a resource nobody else uses
        senses exactly zero energy. While a row has at least as many such free resources as there are
        candidates, its candidate set is a random subset of the free ones, and a uniform pick from it
        is a uniform pick among all free resources: drawn directly, without measuring energies.
        """
        n_res = self.n_resources
        n_cand = max(1, math.ceil(self.cfg.candidate_fraction * n_res))
        on = self.resource >= 0
        occupancy = np.bincount(
            (self._row_offset + self.resource)[on], minlength=self.resource.shape[0] * n_res
        ).reshape(-1, n_res)  # (E, K) transmitters per resource
        own = np.maximum(self.resource[env, tx], 0)
        alone = on[env, tx] & (occupancy[env, own] == 1)  # the chooser's own resource, held by it alone
        n_free = (occupancy == 0).sum(axis=1)[env] + alone
        choice = np.full(env.size, -1, dtype=np.int64)
        # Two blind tries settle most rows of a lightly loaded channel at O(1) each...
        todo = np.flatnonzero(n_free >= n_cand)
        for _ in range(2):
            c = (rng.random(todo.size) * n_res).astype(np.int64)
            hit = occupancy[env[todo], c] == ((c == own[todo]) & alone[todo])  # nobody else on c
            choice[todo[hit]] = c[hit]
            todo = todo[~hit]
        if todo.size:  # ...the rest take the nth free resource, n uniform
            free = occupancy[env[todo]] == 0  # (R', K)
            free[np.arange(todo.size), own[todo]] |= alone[todo]
            n_seen = free.cumsum(axis=1)
            nth = (rng.random(todo.size) * n_seen[:, -1]).astype(np.int64)
            choice[todo] = np.argmax(n_seen > nth[:, None], axis=1)
        if n_free.min() < n_cand:
            crowded = np.flatnonzero(n_free < n_cand)
            energy = sensed_energy_mw(x_m, y_m, self.resource, env[crowded], tx[crowded], n_res, self.cfg)
            choice[crowded] = choose_by_sensing(energy, self.cfg.candidate_fraction, rng)
        return choice

    def initial_allocation(
        self, active: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, rng: np.random.Generator, rounds: int = 10
    ) -> None:
        """Reservations for a fresh scene: random groups choose one after another by sensing.

        Starting from uniform random choices would leave a collision-heavy scene that SPS needs tens
        of seconds to sort out; sequential groups approximate its steady state, where a reselecting
        vehicle sees everyone else's reservation.
        """
        self.resource[:] = -1
        self.counter[:] = 0
        group = rng.integers(0, rounds, size=active.shape)
        for g in range(rounds):
            self.select(active & (group == g), x_m, y_m, rng)

    def release(self, mask: np.ndarray) -> None:
        """Slots in `mask` stop transmitting (a background vehicle left)."""
        self.resource[mask] = -1
        self.counter[mask] = 0

    def advance(self, active: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, rng: np.random.Generator) -> None:
        """Count one transmission of every active transmitter; keep or reselect the expired ones."""
        self.counter -= active
        env, tx = np.nonzero(active & (self.counter <= 0))
        if env.size == 0:
            return
        move = rng.random(env.size) >= self.cfg.keep_probability
        if move.any():  # choose before the counters change: sensing sees the last interval
            self.resource[env[move], tx[move]] = self._choose(env[move], tx[move], x_m, y_m, rng)
        # Kept or moved, every expired reservation starts a fresh counter.
        self.counter[env, tx] = draw_counters(env.size, self.cfg.reselection_min, self.cfg.reselection_max, rng)


class NumbaSps(Sps):
    """Sps with advance compiled by numba (dct.channel.numba_kernels.sps_advance): the same draws from the
    same stream in the same order, so the same reservations; crowded choices still sense in numpy."""

    def __init__(self, cfg: Cv2xConfig):
        super().__init__(cfg)
        from dct.channel import numba_kernels  # numba is optional: imported only when this kernel runs

        self._kernels = numba_kernels
        self._boxed = numba_kernels.BoxedStream()  # the stream as sps_advance takes it
        self.n_cand = max(1, math.ceil(cfg.candidate_fraction * self.n_resources))

    def advance(self, active: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, rng: np.random.Generator) -> None:
        cfg = self.cfg
        self.settle(*self._kernels.sps_advance_boxed(
            self._boxed(rng), np.ascontiguousarray(active, dtype=bool), self.resource, self.counter, self.n_resources,
            self.n_cand, cfg.keep_probability, cfg.reselection_min, cfg.reselection_max,
        ), x_m, y_m, rng)

    def settle(self, env: np.ndarray, tx: np.ndarray, movers: np.ndarray, choice: np.ndarray, crowded: np.ndarray,
               done: bool, x_m: np.ndarray, y_m: np.ndarray, rng: np.random.Generator) -> None:
        """Finish what sps_advance (its six results first) left undone: nothing when done."""
        if done:
            return
        cfg = self.cfg
        # rows with fewer free resources than candidates: sensing as in Sps._choose, then the counters
        m_env, m_tx = env[movers], tx[movers]
        energy = sensed_energy_mw(x_m, y_m, self.resource, m_env[crowded], m_tx[crowded], self.n_resources, cfg)
        choice[crowded] = choose_by_sensing(energy, cfg.candidate_fraction, rng)
        self.resource[m_env, m_tx] = choice
        self.counter[env, tx] = draw_counters(env.size, cfg.reselection_min, cfg.reselection_max, rng)
