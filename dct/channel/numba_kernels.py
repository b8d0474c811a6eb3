"""numba twins of the mailbox's post / read and of the C-V2X link arithmetic (signal power to delivery).

Each function repeats its numpy reference operation by operation, in the same order and with the same
float expressions (no fastmath, so no reassociation or fused multiply-adds), which makes the results
bit-identical; random numbers are drawn by the caller from the same numpy Generator in the same order,
so the streams stay those of the reference. tests/test_kernel.py holds the two to it.
Importing this module imports numba: dct.channel.kernel decides whether to.
"""

from __future__ import annotations

import numba
import numpy as np

_EPS = 1e-9  # dct.channel.mailbox._EPS
_JIT = dict(cache=True, nogil=True)


# --------------------------------------------------------------------------- mailbox
@numba.njit(**_JIT)
def _accept(held, held_step, e, s, r, sample, sample_step):
    """Mailbox._accept for one link: hold `sample` (F,) if it is newer than what is held."""
    if sample_step > held_step[e, s, r]:
        held[e, s, r, :] = sample
        held_step[e, s, r] = sample_step


@numba.njit(**_JIT)
def deliver_through(target, upto, ring, held, held_step, pend, pend_step):
    """Mailbox._deliver_through: move the in-flight packets arriving by target[e] into the held buffer."""
    n_envs, n = held_step.shape[0], held_step.shape[1]
    for e in range(n_envs):
        gap = min(target[e] - upto[e], ring)
        for k in range(1, gap + 1):
            slot = (upto[e] + k) % ring
            for s in range(n):
                for r in range(n):
                    step = pend_step[slot, e, s, r]
                    if step >= 0:
                        _accept(held, held_step, e, s, r, pend[slot, e, s, r], step)
                        pend_step[slot, e, s, r] = -1
        upto[e] = max(upto[e], target[e])


@numba.njit(**_JIT)
def post(steps, samples, delivered, delay_ms, dt_ms, max_lag_steps, ring, held, held_step, own, pend,
         pend_step, upto, last_drop):
    """Mailbox.post in place: samples (E, N, F) of step steps[e] go out with the channel outcome."""
    deliver_through(steps, upto, ring, held, held_step, pend, pend_step)
    own[:] = samples
    n_envs, n = delivered.shape[0], delivered.shape[1]
    for e in range(n_envs):
        for s in range(n):
            for r in range(n):
                if s == r:
                    last_drop[e, s, r] = False
                    continue
                lag = np.ceil(delay_ms[e, s, r] / dt_ms - _EPS)  # nan (not delivered) fails every comparison
                ok = delivered[e, s, r] and lag <= max_lag_steps
                last_drop[e, s, r] = not ok
                if not ok:
                    continue
                if lag <= 0:
                    _accept(held, held_step, e, s, r, own[e, s], steps[e])
                else:
                    slot = (steps[e] + np.int64(lag)) % ring
                    pend[slot, e, s, r, :] = own[e, s]
                    pend_step[slot, e, s, r] = steps[e]


@numba.njit(**_JIT)
def read(steps, dt_ms, max_age_ms, ring, held, held_step, own, pend, pend_step, upto):
    """Mailbox.read: (samples (E, N, N, F), age_ms (E, N, N), available (E, N, N))."""
    deliver_through(steps, upto, ring, held, held_step, pend, pend_step)
    n_envs, n, n_features = held.shape[0], held.shape[1], held.shape[3]
    samples = held.copy()
    age_ms = np.empty((n_envs, n, n))
    available = np.empty((n_envs, n, n), dtype=np.bool_)
    for e in range(n_envs):
        for s in range(n):
            for r in range(n):
                if s == r:
                    samples[e, s, s, :] = own[e, s]
                    age_ms[e, s, r] = 0.0
                    available[e, s, r] = True
                elif held_step[e, s, r] >= 0:
                    age = (steps[e] - held_step[e, s, r]) * dt_ms
                    age_ms[e, s, r] = age
                    available[e, s, r] = age <= max_age_ms + _EPS
                else:
                    age_ms[e, s, r] = np.nan
                    available[e, s, r] = False
    return samples, age_ms, available
