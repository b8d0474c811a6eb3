"""Per-receiver buffer of the newest correctly received sample from each sender, with its age."""

from __future__ import annotations

import math

import numpy as np

from dct.channel.base import Transmission
from dct.errors import DctError

_EPS = 1e-9  # float slack so that a delay of exactly k steps counts as k steps


class Mailbox:
    """What every receiver knows about every sender, over E envs of N vehicles, samples of F features.

    `post(step, samples, tx)` hands over every sender's sample taken at `step` and the channel's
    verdict; a delivered packet with delay xi becomes usable from step + ceil(xi / dt) (xi = 0: this
    very step) and waits in a small ring of in-flight packets until then. A packet that would arrive
    older than `max_age_ms` is dropped. `read(step)` returns, per [sender][receiver], the newest held
    sample, its age (now minus its sample time) and whether it is fresh enough to use. A vehicle
    always holds its own current sample with age 0.

    `step` may be one int for all envs or an (E,) array (envs that reset on their own); it must only
    grow within an env between resets.
    """

    def __init__(self, n_envs: int, n_vehicles: int, n_features: int, dt_s: float, max_age_ms: float):
        if dt_s <= 0 or max_age_ms <= 0:
            raise DctError("mailbox: dt_s and max_age_ms must be positive")
        self.n_envs, self.n_vehicles, self.n_features = n_envs, n_vehicles, n_features
        self.dt_ms = dt_s * 1000.0
        self.max_age_ms = max_age_ms
        self.max_lag_steps = math.floor(max_age_ms / self.dt_ms + _EPS)
        self.ring = self.max_lag_steps + 1  # in-flight arrivals span [now, now + max_lag]
        e, n, f, k = n_envs, n_vehicles, n_features, self.ring
        self._held = np.zeros((e, n, n, f))
        self._held_step = np.full((e, n, n), -1, dtype=np.int64)
        self._own = np.zeros((e, n, f))
        self._pend = np.zeros((k, e, n, n, f))
        self._pend_step = np.full((k, e, n, n), -1, dtype=np.int64)  # sample step; -1: empty slot
        self._pend_arrival = np.zeros((k, e, n, n), dtype=np.int64)
        self._diag = np.arange(n)
        self._links = ~np.eye(n, dtype=bool)
        self._grid = np.indices((e, n, n))
        self.last_drop = np.zeros((e, n, n), dtype=bool)

    def reset(self, env_mask: np.ndarray | None = None) -> None:
        """Forget everything held and in flight, for all envs or those where `env_mask` is True."""
        m = slice(None) if env_mask is None else np.asarray(env_mask, dtype=bool)
        self._held[m] = 0.0
        self._held_step[m] = -1
        self._own[m] = 0.0
        self._pend_step[:, m] = -1
        self.last_drop[m] = False

    def _steps(self, step: int | np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.asarray(step, dtype=np.int64), (self.n_envs,))

    def post(self, step: int | np.ndarray, samples: np.ndarray, tx: Transmission) -> None:
        """Every sender's sample taken at `step` ((E, N, F)) goes out with the channel outcome `tx`."""
        steps = self._steps(step)
        self._deliver(steps - 1)  # keeps every in-flight arrival within [step, step + max_lag]
        self._own = np.array(samples, dtype=float)
        with np.errstate(invalid="ignore"):
            lag = np.ceil(np.nan_to_num(tx.delay_ms, nan=np.inf) / self.dt_ms - _EPS)
        ok = tx.delivered & self._links & (lag <= self.max_lag_steps)
        self.last_drop = self._links & ~ok
        e, s, r = np.nonzero(ok)
        if e.size == 0:
            return
        arrival = steps[e] + lag[e, s, r].astype(np.int64)
        slot = arrival % self.ring
        # The ring holds distinct arrival steps, so an entry in this slot for this link arrives with
        # this packet and carries an older sample: the new one replaces it.
        self._pend[slot, e, s, r] = self._own[e, s]
        self._pend_step[slot, e, s, r] = steps[e]
        self._pend_arrival[slot, e, s, r] = arrival

    def _deliver(self, steps: np.ndarray) -> None:
        """Move every in-flight packet due by `steps` (E,) into the held buffer when it is newer."""
        due = (self._pend_step >= 0) & (self._pend_arrival <= steps[None, :, None, None])
        if not due.any():
            return
        cand = np.where(due, self._pend_step, -1)
        k = np.argmax(cand, axis=0)  # (E, N, N): the newest due sample per link
        best = np.take_along_axis(cand, k[None], axis=0)[0]
        update = best > self._held_step
        ge, gs, gr = self._grid
        newest = self._pend[k, ge, gs, gr]  # (E, N, N, F)
        self._held = np.where(update[..., None], newest, self._held)
        self._held_step = np.where(update, best, self._held_step)
        self._pend_step[due] = -1

    def read(self, step: int | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(samples (E, N, N, F) [sender][receiver], age_ms (E, N, N) nan where none, available (E, N, N))."""
        steps = self._steps(step)
        self._deliver(steps)
        held = self._held_step >= 0
        samples = self._held.copy()
        samples[:, self._diag, self._diag] = self._own
        age_ms = np.where(held, (steps[:, None, None] - self._held_step) * self.dt_ms, np.nan)
        age_ms[:, self._diag, self._diag] = 0.0
        with np.errstate(invalid="ignore"):
            available = held & (age_ms <= self.max_age_ms + _EPS)
        available[:, self._diag, self._diag] = True
        return samples, age_ms, available
