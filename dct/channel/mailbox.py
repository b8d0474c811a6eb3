"""Per-receiver buffer of the newest correctly received sample from each sender, with its age."""

from __future__ import annotations

import math

import numpy as np

from dct.channel.base import Transmission
from dct.core.errors import DctError

_EPS = 1e-9  # float slack so that a delay of exactly k steps counts as k steps
_FRESH = -(2**62)  # "nothing delivered yet": the first delivery sweeps the whole ring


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
        self.ring = max(1, self.max_lag_steps)  # in-flight arrivals span [now + 1, now + max_lag]
        e, n, f, k = n_envs, n_vehicles, n_features, self.ring
        self._held = np.zeros((e, n, n, f))
        self._held_step = np.full((e, n, n), -1, dtype=np.int64)
        self._own = np.zeros((e, n, f))
        self._pend = np.zeros((k, e, n, n, f))
        self._pend_step = np.full((k, e, n, n), -1, dtype=np.int64)  # sample step; -1: empty slot
        self._upto = np.full(e, _FRESH, dtype=np.int64)  # per env: every arrival up to here is delivered
        self._envs = np.arange(e)
        self._diag = np.arange(n)
        self._links = ~np.eye(n, dtype=bool)
        self.last_drop = np.zeros((e, n, n), dtype=bool)

    def reset(self, env_mask: np.ndarray | None = None) -> None:
        """Forget everything held and in flight, for all envs or those where `env_mask` is True."""
        m = slice(None) if env_mask is None else np.asarray(env_mask, dtype=bool)
        self._held[m] = 0.0
        self._held_step[m] = -1
        self._own[m] = 0.0
        self._pend_step[:, m] = -1
        self._upto[m] = _FRESH
        self.last_drop[m] = False

    def _steps(self, step: int | np.ndarray) -> np.ndarray:
        if isinstance(step, int | np.integer):  # the env's one tick: a third of broadcast_to's cost
            return np.full(self.n_envs, step, dtype=np.int64)
        return np.broadcast_to(np.asarray(step, dtype=np.int64), (self.n_envs,))

    def post(self, step: int | np.ndarray, samples: np.ndarray, tx: Transmission) -> None:
        """Every sender's sample taken at `step` ((E, N, F)) goes out with the channel outcome `tx`."""
        steps = self._steps(step)
        # Arrivals due by now are taken first (read(step) would take them anyway), so what stays in
        # flight arrives within [step + 1, step + max_lag]: distinct steps, one ring slot each.
        self._deliver_through(steps)
        self._own = np.array(samples, dtype=float)
        lag = np.ceil(tx.delay_ms / self.dt_ms - _EPS)  # nan (not delivered) fails every comparison
        ok = tx.delivered & self._links & (lag <= self.max_lag_steps)
        self.last_drop = self._links & ~ok
        now = ok & (lag <= 0)
        if now.any():
            self._accept(now, self._own[:, :, None, :], steps[:, None, None])
        e, s, r = np.nonzero(ok & (lag > 0))
        if e.size:
            # A packet of this link already in the slot arrives with this one and carries an older
            # sample: the new one replaces it.
            slot = (steps[e] + lag[e, s, r].astype(np.int64)) % self.ring
            self._pend[slot, e, s, r] = self._own[e, s]
            self._pend_step[slot, e, s, r] = steps[e]

    def _accept(self, mask: np.ndarray, samples: np.ndarray, sample_step: np.ndarray) -> None:
        """Hold the arriving samples where `mask` and they are newer than what is held."""
        update = mask & (sample_step > self._held_step)
        self._held = np.where(update[..., None], samples, self._held)
        self._held_step = np.where(update, sample_step, self._held_step)

    def _deliver_through(self, target: np.ndarray) -> None:
        """Move every in-flight packet arriving by step `target` (E,) into the held buffer."""
        gap = np.minimum(target - self._upto, self.ring)  # beyond `ring` steps every slot is due
        for k in range(1, int(gap.max()) + 1):
            self._take((self._upto + k) % self.ring, (gap >= k)[:, None, None])
        self._upto = np.maximum(self._upto, target)

    def _take(self, slot: np.ndarray, env_due: np.ndarray) -> None:
        """Deliver ring slot `slot[e]` of each env where env_due (E, 1, 1), and empty it."""
        pend_step = self._pend_step[slot, self._envs]  # (E, N, N)
        due = env_due & (pend_step >= 0)
        if due.any():
            self._accept(due, self._pend[slot, self._envs], pend_step)
            self._pend_step[slot, self._envs] = np.where(due, -1, pend_step)

    def post_read(
        self, step: int, position_m: np.ndarray, speed_mps: np.ndarray, accel_mps2: np.ndarray, t_s: float,
        tx: Transmission,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the env does with every broadcast: post each vehicle's sample X_j = {p, v, acc, t} (E, N, 4)
        taken at `step` (sample time t_s), then read at that step; read's result."""
        samples = np.stack([position_m, speed_mps, accel_mps2, np.full(position_m.shape, t_s)], axis=-1)
        self.post(step, samples, tx)
        return self.read(step)

    def read(self, step: int | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(samples (E, N, N, F) [sender][receiver], age_ms (E, N, N) nan where none, available (E, N, N))."""
        steps = self._steps(step)
        self._deliver_through(steps)
        held = self._held_step >= 0
        samples = self._held.copy()
        samples[:, self._diag, self._diag] = self._own
        age_ms = np.where(held, (steps[:, None, None] - self._held_step) * self.dt_ms, np.nan)
        age_ms[:, self._diag, self._diag] = 0.0
        available = held & (age_ms <= self.max_age_ms + _EPS)
        available[:, self._diag, self._diag] = True
        return samples, age_ms, available


class NumbaMailbox(Mailbox):
    """The Mailbox with post and read compiled by numba (dct.channel.numba_kernels): the same numbers."""

    def __init__(self, n_envs: int, n_vehicles: int, n_features: int, dt_s: float, max_age_ms: float):
        super().__init__(n_envs, n_vehicles, n_features, dt_s, max_age_ms)
        from dct.channel import numba_kernels  # numba is optional: imported only when this kernel runs

        self._kernels = numba_kernels

    def post(self, step: int | np.ndarray, samples: np.ndarray, tx: Transmission) -> None:
        # fresh arrays for what the reference replaces each post, so no caller sees them change later
        self._own = np.empty_like(self._own)
        self.last_drop = np.empty_like(self.last_drop)
        self._kernels.post(
            self._steps(step), np.asarray(samples, dtype=float), np.asarray(tx.delivered, dtype=bool),
            np.asarray(tx.delay_ms, dtype=float), self.dt_ms, self.max_lag_steps, self.ring, self._held,
            self._held_step, self._own, self._pend, self._pend_step, self._upto, self.last_drop,
        )

    def post_read(
        self, step: int, position_m: np.ndarray, speed_mps: np.ndarray, accel_mps2: np.ndarray, t_s: float,
        tx: Transmission,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # one compiled call instead of the samples' stack, post and read (three calls and their copies)
        self._own = np.empty_like(self._own)
        self.last_drop = np.empty_like(self.last_drop)
        return self._kernels.broadcast(
            self._steps(step), position_m, speed_mps, accel_mps2, float(t_s), np.asarray(tx.delivered, dtype=bool),
            np.asarray(tx.delay_ms, dtype=float), self.dt_ms, self.max_lag_steps, self.max_age_ms, self.ring,
            self._held, self._held_step, self._own, self._pend, self._pend_step, self._upto, self.last_drop,
        )

    def read(self, step: int | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._kernels.read(
            self._steps(step), self.dt_ms, self.max_age_ms, self.ring, self._held, self._held_step, self._own,
            self._pend, self._pend_step, self._upto,
        )


def make_mailbox(kernel: str, n_envs: int, n_vehicles: int, n_features: int, dt_s: float,
                 max_age_ms: float) -> Mailbox:
    """The mailbox of a resolved sim.kernel (dct.channel.kernel.resolve_kernel): numpy or numba."""
    cls = NumbaMailbox if kernel == "numba" else Mailbox
    return cls(n_envs, n_vehicles, n_features, dt_s, max_age_ms)
