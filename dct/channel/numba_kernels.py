"""numba twins of the mailbox's post / read, the C-V2X link arithmetic (signal power to delivery) and SPS advance.

One module, so that numba's cache (keyed on this file) never keeps a kernel compiled against an older
version of another it calls.

Each function repeats its numpy reference operation by operation, in the same order and with the same
float expressions (no fastmath, so no reassociation or fused multiply-adds), which makes the results
bit-identical; random numbers are drawn by the caller from the same numpy Generator in the same order,
so the streams stay those of the reference. tests/test_kernel.py holds the two to it.
Importing this module imports numba: dct.channel.kernel decides whether to.
"""

from __future__ import annotations

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

_EPS = 1e-9  # dct.channel.mailbox._EPS
_JIT = dict(cache=True, nogil=True)


# --------------------------------------------------------------------------- the random stream
@structref.register
class _RngBoxType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class RngBox(structref.StructRefProxy):
    """A numpy Generator as numba holds it natively, for kernels that draw on every step.

    Handing a kernel the Generator itself costs tens of µs a call: numba builds the Generator's type
    anew and casts its bit generator's three ctypes function pointers on every call. The box is
    unboxed once, here; a kernel takes it for a few µs and draws through `box.rng`, which advances
    the Generator's own bit generator state, so the stream is the one the Generator draws from.
    """

    def __new__(cls, rng: np.random.Generator):
        return structref.StructRefProxy.__new__(cls, rng)


structref.define_proxy(RngBox, _RngBoxType, ["rng"])


class BoxedStream:
    """The RngBox of the last Generator asked for (a channel's stream changes only at its reset)."""

    def __init__(self):
        self._rng, self._box = None, None

    def __call__(self, rng: np.random.Generator) -> RngBox:
        if rng is not self._rng:
            self._rng, self._box = rng, RngBox(rng)
        return self._box


# --------------------------------------------------------------------------- mailbox
@numba.njit(**_JIT)
def _copy_row(dst, src):
    """dst[:] = src for two (F,) rows, element by element: a slice assignment's broadcasting checks cost
    more than copying a sample's four numbers."""
    for f in range(dst.shape[0]):
        dst[f] = src[f]


@numba.njit(**_JIT)
def _accept(held, held_step, e, s, r, sample, sample_step):
    """Mailbox._accept for one link: hold `sample` (F,) if it is newer than what is held."""
    if sample_step > held_step[e, s, r]:
        _copy_row(held[e, s, r], sample)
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
                    _copy_row(pend[slot, e, s, r], own[e, s])
                    pend_step[slot, e, s, r] = steps[e]


@numba.njit(**_JIT)
def read(steps, dt_ms, max_age_ms, ring, held, held_step, own, pend, pend_step, upto):
    """Mailbox.read: (samples (E, N, N, F), age_ms (E, N, N), available (E, N, N))."""
    deliver_through(steps, upto, ring, held, held_step, pend, pend_step)
    n_envs, n = held.shape[0], held.shape[1]
    samples = held.copy()
    age_ms = np.empty((n_envs, n, n))
    available = np.empty((n_envs, n, n), dtype=np.bool_)
    for e in range(n_envs):
        for s in range(n):
            for r in range(n):
                if s == r:
                    _copy_row(samples[e, s, s], own[e, s])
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


@numba.njit(**_JIT)
def broadcast(steps, position_m, speed_mps, accel_mps2, t_s, delivered, delay_ms, dt_ms, max_lag_steps, max_age_ms,
              ring, held, held_step, own, pend, pend_step, upto, last_drop):
    """Mailbox.post_read in one call: every vehicle's sample X_j = {p, v, acc, t} (observe.SAMPLE_FIELDS) of
    step steps[e] goes out with the channel outcome, then the receivers read at that step."""
    n_envs, n = position_m.shape
    samples = np.empty((n_envs, n, 4))
    for e in range(n_envs):
        for i in range(n):
            samples[e, i, 0] = position_m[e, i]
            samples[e, i, 1] = speed_mps[e, i]
            samples[e, i, 2] = accel_mps2[e, i]
            samples[e, i, 3] = t_s
    post(steps, samples, delivered, delay_ms, dt_ms, max_lag_steps, ring, held, held_step, own, pend, pend_step, upto,
         last_drop)
    return read(steps, dt_ms, max_age_ms, ring, held, held_step, own, pend, pend_step, upto)


# --------------------------------------------------------------------------- abstract channel
@numba.njit(**_JIT)
def lossy_links(u_loss, u_flip, bad, delay_draw_ms, gilbert_elliott, loss_good, loss_bad, p_bad_to_good,
                p_good_to_bad):
    """AbstractChannel.transmit after its draws: LossProcess.sample (Bernoulli(loss_good) when not
    gilbert_elliott; else the loss of each link's state, then the chain steps on u_flip) and the delays.

    Returns (delivered, delay_ms, bad after the step), each (E, N, N); the diagonal is delivered with
    no delay and never lost, a lost packet's delay is NaN.
    """
    n_envs, n = u_loss.shape[0], u_loss.shape[1]
    delivered = np.empty((n_envs, n, n), dtype=np.bool_)
    delay_ms = np.empty((n_envs, n, n))
    bad_next = bad.copy()
    for e in range(n_envs):
        for s in range(n):
            for r in range(n):
                if gilbert_elliott:
                    lost = u_loss[e, s, r] < (loss_bad if bad[e, s, r] else loss_good)
                    flip = u_flip[e, s, r] < (p_bad_to_good if bad[e, s, r] else p_good_to_bad)
                    bad_next[e, s, r] = bad[e, s, r] != flip
                else:
                    lost = u_loss[e, s, r] < loss_good
                lost = lost and s != r
                delivered[e, s, r] = not lost
                delay_ms[e, s, r] = np.nan if lost else (delay_draw_ms[e, s, r] if s != r else 0.0)
    return delivered, delay_ms, bad_next


# --------------------------------------------------------------------------- C-V2X links
@numba.njit(**_JIT)
def cv2x_signal(position_m, shadow_db, fading, resource, active, budget0_db, db_to_neper, exponent, min_dist_m):
    """The platoon's signal power and its co-channel pairs, as Cv2xChannel.transmit computes them.

    signal_mw (E, N, N) [sender][receiver], 0 on the diagonal: rx_power_mw of |x_s - x_r|, where
    budget0_db = Tx power + both antenna gains - A0. Pairs (env, sender, interferer) in np.nonzero's order
    (cochannel_pairs); the background interferers among them once each, sorted by (env, slot), with
    bg_index[e, k] their row (-1: none).
    """
    n_envs, n = position_m.shape
    n_tx = resource.shape[1]
    signal = np.empty((n_envs, n, n))
    for e in range(n_envs):
        for s in range(n):
            for r in range(n):
                if s == r:
                    signal[e, s, r] = 0.0
                    continue
                log_d = np.log(max(abs(position_m[e, s] - position_m[e, r]), min_dist_m))
                budget_db = budget0_db - shadow_db[e, s, r]
                signal[e, s, r] = fading[e, s, r] * np.exp(db_to_neper * budget_db - exponent * log_d)
    # the co-channel test reads the sender's resource first: it is rarely shared, so most transmitters
    # fail the first comparison (the same pairs as testing in cochannel_pairs' order, only fewer reads)
    n_pairs = 0
    for e in range(n_envs):
        for s in range(n):
            own = resource[e, s]
            if own < 0:
                continue  # no resource: no transmitter shares it (resource[e, k] >= 0 fails)
            for k in range(n_tx):
                if resource[e, k] == own and k != s and active[e, k]:
                    n_pairs += 1
    pair_env = np.empty(n_pairs, dtype=np.int64)
    pair_sender = np.empty(n_pairs, dtype=np.int64)
    pair_k = np.empty(n_pairs, dtype=np.int64)
    bg_index = np.full((n_envs, n_tx), -1, dtype=np.int64)
    p = 0
    for e in range(n_envs):
        for s in range(n):
            own = resource[e, s]
            if own < 0:
                continue
            for k in range(n_tx):
                if resource[e, k] == own and k != s and active[e, k]:
                    pair_env[p], pair_sender[p], pair_k[p] = e, s, k
                    p += 1
                    if k >= n:
                        bg_index[e, k] = 0
    n_bg = 0
    for e in range(n_envs):
        for k in range(n, n_tx):
            if bg_index[e, k] >= 0:
                n_bg += 1
    bg_env = np.empty(n_bg, dtype=np.int64)
    bg_slot = np.empty(n_bg, dtype=np.int64)
    i = 0
    for e in range(n_envs):
        for k in range(n, n_tx):
            if bg_index[e, k] >= 0:
                bg_index[e, k] = i
                bg_env[i], bg_slot[i] = e, k - n
                i += 1
    return signal, pair_env, pair_sender, pair_k, bg_env, bg_slot, bg_index


@numba.njit(**_JIT)
def cv2x_deliver(signal, pair_env, pair_sender, pair_k, bg_index, bg_rows, noise_mw, per_sinr_db, per_values,
                 subframe, u, sent_offset_ms, subframe_ms):
    """SINR, delivery and delay of every platoon link, as Cv2xChannel.transmit computes them from the
    signal and pairs of cv2x_signal, the background rows (P, N) and the receive uniforms u (E, N, N)."""
    n_envs, n = signal.shape[0], signal.shape[1]
    interference = np.zeros((n_envs, n, n))
    for p in range(pair_env.size):  # in pair order: the order of np.bincount's sums
        e, s, k = pair_env[p], pair_sender[p], pair_k[p]
        for r in range(n):
            if k < n:
                interference[e, s, r] += signal[e, k, r]
            else:
                interference[e, s, r] += bg_rows[bg_index[e, k], r]
    sinr = np.empty((n_envs, n, n))
    delivered = np.empty((n_envs, n, n), dtype=np.bool_)
    delay_ms = np.empty((n_envs, n, n))
    for e in range(n_envs):
        for s in range(n):
            for r in range(n):
                sinr[e, s, r] = np.nan if s == r else 10.0 * np.log10(signal[e, s, r] / (interference[e, s, r] + noise_mw))
    # one interp over every link: numba's scalar np.interp allocates per call, the array form once
    per = np.interp(sinr.ravel(), per_sinr_db, per_values).reshape(sinr.shape)
    for e in range(n_envs):
        for s in range(n):
            for r in range(n):
                if s == r:
                    delivered[e, s, r] = True
                    delay_ms[e, s, r] = 0.0
                    continue
                ok = u[e, s, r] >= per[e, s, r] and subframe[e, s] != subframe[e, r]
                delivered[e, s, r] = ok
                delay_ms[e, s, r] = (subframe[e, s] + 1) * subframe_ms + sent_offset_ms if ok else np.nan
    return delivered, delay_ms, sinr


@numba.njit(**_JIT)
def _ar1_shadow_db(shadow_db, travelled_m, std_db, decorrelation_m, z):
    """cv2x_radio.shadowing_step of one link: a X + sqrt(1 - a^2) sigma z, a = exp(-travelled / d_corr)."""
    a = np.exp(-travelled_m / decorrelation_m)
    return a * shadow_db + np.sqrt(1.0 - a * a) * std_db * z


PAIRWISE_BLOCK = 128  # numpy's pairwise blocksize: rows up to this long are summed without splitting


@numba.njit(**_JIT)
def _pairwise_sum(a, n):
    """The sum of a[:n], n <= PAIRWISE_BLOCK, in numpy's own order (eight accumulators), which np.add.reduce
    of a contiguous row adds to its identity 0.0. (Longer rows split in halves, recursively: not here, as a
    recursive kernel does not load from numba's cache.)"""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    i = 8
    while i < n - n % 8:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


@numba.njit(**_JIT)
def row_means(x):
    """np.mean(x, axis=1) of a C-contiguous (E, N) float array, N <= PAIRWISE_BLOCK, bit for bit (what
    cv2x_step computes)."""
    out = np.empty(x.shape[0])
    for e in range(x.shape[0]):
        out[e] = (0.0 + _pairwise_sum(x[e], x.shape[1])) / x.shape[1]
    return out


@numba.njit(**_JIT)
def background_rows(rng, bg_env, bg_slot, position_m, tx_x_m, tx_y_m, odometer_m, shadow_bg_db, seen_at_m, std_db,
                    decorrelation_m, budget0_db, db_to_neper, exponent, min_dist_m):
    """Cv2xChannel._background_rx_mw: (P, N) power of the co-channel background transmitters (bg_env, bg_slot)
    at every platoon receiver, their shadowing advanced lazily in place; the normals first, then the
    fading, as the reference draws them."""
    n = position_m.shape[1]
    n_bg = bg_env.size
    rows = np.zeros((n_bg, n))
    if n_bg == 0:
        return rows
    z = rng.standard_normal((n_bg, n))
    for p in range(n_bg):
        e, b = bg_env[p], bg_slot[p]
        for r in range(n):
            link_odo_m = 0.5 * (odometer_m[e, n + b] + odometer_m[e, r])
            sh = _ar1_shadow_db(shadow_bg_db[e, b, r], link_odo_m - seen_at_m[e, b, r], std_db, decorrelation_m,
                                z[p, r])
            shadow_bg_db[e, b, r] = sh
            seen_at_m[e, b, r] = link_odo_m
            rows[p, r] = sh  # the shadowing until the fading is drawn
    fading = rng.exponential(1.0, (n_bg, n))
    for p in range(n_bg):
        e, b = bg_env[p], bg_slot[p]
        for r in range(n):
            dist_m = np.hypot(tx_x_m[e, n + b] - position_m[e, r], tx_y_m[e, n + b])
            log_d = np.log(dist_m if (dist_m >= min_dist_m or dist_m != dist_m) else min_dist_m)  # np.maximum's NaN
            rows[p, r] = fading[p, r] * np.exp(db_to_neper * (budget0_db - rows[p, r]) - exponent * log_d)
    return rows


@numba.njit(**_JIT)
def cv2x_step(rng_box, position_m, centre_m, bg_x_m, bg_step_m, window_m, tx_y_m, prev_x_m, prev_y_m, active,
              upper, odometer_m, shadow_pp_db, shadow_bg_db, seen_at_m, resource, counter, n_subchannels,
              std_db, decorrelation_m, budget0_db, db_to_neper, exponent, min_dist_m, noise_mw, per_sinr_db,
              per_values, processing_ms, subframe_ms, n_resources, n_cand, keep_probability, reselection_min,
              reselection_max):
    """Cv2xChannel.transmit of a running numpy-background scene in one call: the background moves and wraps
    (NumpyBackground.step), odometers and platoon shadowing advance (_follow_scene), the links are
    evaluated (_links_numba) and SPS counts down and reselects (sps_advance), with every draw from `rng`
    in the reference's order (numba's Generator methods give numpy's numbers from the same stream).

    rng_box is the stream's RngBox. centre_m (E,) is the platoon's mean position; empty, it is computed here
    as np.mean(position_m, axis=1) computes it (row_means: position_m C-contiguous, N <= PAIRWISE_BLOCK).
    odometer_m, shadow_bg_db, seen_at_m, resource and counter are updated in place. Returns (tx_x_m,
    bg_x_m, shadow_pp_db, delivered, delay_ms, sinr_db) and sps_advance's six results: done False leaves
    the crowded reselections to the caller, as NumbaSps.advance does.
    """
    rng = rng_box.rng
    n_envs, n = position_m.shape
    n_tx = prev_x_m.shape[1]
    if centre_m.size == 0:
        centre_m = row_means(position_m)
    # NumpyBackground.step, then the transmitters' x: the platoon followed by the background
    bg_new = np.empty_like(bg_x_m)
    tx_x = np.empty((n_envs, n_tx))
    for e in range(n_envs):
        for i in range(n):
            tx_x[e, i] = position_m[e, i]
        for b in range(bg_x_m.shape[1]):
            moved = bg_x_m[e, b] + bg_step_m
            rel = moved - centre_m[e] + 0.5 * window_m
            x = moved - window_m * np.floor(rel / window_m)
            bg_new[e, b] = x
            tx_x[e, n + b] = x
    # _follow_scene: a wrap decorrelates (its jump counts as travel)
    travelled = np.empty((n_envs, n_tx))
    for e in range(n_envs):
        for t in range(n_tx):
            travelled[e, t] = np.hypot(tx_x[e, t] - prev_x_m[e, t], tx_y_m[e, t] - prev_y_m[e, t])
            odometer_m[e, t] += travelled[e, t]
    normals = rng.standard_normal((n_envs, n, n))  # _symmetric_normals: the upper triangle mirrored
    shadow_new = np.empty((n_envs, n, n))
    for e in range(n_envs):
        for s in range(n):
            for r in range(n):
                z = normals[e, s, r] * upper[s, r] + normals[e, r, s] * upper[r, s]
                link_m = 0.5 * (travelled[e, s] + travelled[e, r])
                shadow_new[e, s, r] = _ar1_shadow_db(shadow_pp_db[e, s, r], link_m, std_db, decorrelation_m, z)
    links = _links_then_sps(rng, position_m, tx_x, tx_y_m, active, shadow_new, odometer_m, shadow_bg_db, seen_at_m,
                            resource, counter, n_subchannels, std_db, decorrelation_m, budget0_db, db_to_neper,
                            exponent, min_dist_m, noise_mw, per_sinr_db, per_values, processing_ms, subframe_ms,
                            n_resources, n_cand, keep_probability, reselection_min, reselection_max)
    return (tx_x, bg_new, shadow_new) + links


@numba.njit(**_JIT)
def links_and_sps(rng_box, position_m, tx_x_m, tx_y_m, active, shadow_pp_db, odometer_m, shadow_bg_db, seen_at_m,
                  resource, counter, n_subchannels, std_db, decorrelation_m, budget0_db, db_to_neper, exponent,
                  min_dist_m, noise_mw, per_sinr_db, per_values, processing_ms, subframe_ms, n_resources, n_cand,
                  keep_probability, reselection_min, reselection_max):
    """Cv2xChannel._links then NumbaSps.advance's kernel in one call, for a scene the caller follows in numpy
    (SUMO's background, whose vehicles come and go; a scene's first transmit): at E = 1 the ~25 numpy calls
    and three kernel calls it replaces cost more than the arithmetic. On the scene of this step (tx_x_m, tx_y_m, active
    (E, T), the platoon first; shadow_pp_db already advanced). shadow_bg_db, seen_at_m, resource and counter
    are updated in place. Returns (delivered, delay_ms, sinr_db), each (E, N, N), then sps_advance's six
    results (done False: the caller senses the crowded reselections, NumbaSps.settle)."""
    return _links_then_sps(rng_box.rng, position_m, tx_x_m, tx_y_m, active, shadow_pp_db, odometer_m, shadow_bg_db,
                           seen_at_m, resource, counter, n_subchannels, std_db, decorrelation_m, budget0_db,
                           db_to_neper, exponent, min_dist_m, noise_mw, per_sinr_db, per_values, processing_ms,
                           subframe_ms, n_resources, n_cand, keep_probability, reselection_min, reselection_max)


@numba.njit(**_JIT)
def _links_then_sps(rng, position_m, tx_x_m, tx_y_m, active, shadow_pp_db, odometer_m, shadow_bg_db, seen_at_m,
                    resource, counter, n_subchannels, std_db, decorrelation_m, budget0_db, db_to_neper, exponent,
                    min_dist_m, noise_mw, per_sinr_db, per_values, processing_ms, subframe_ms, n_resources, n_cand,
                    keep_probability, reselection_min, reselection_max):
    """The links of one step (_links_numba: fading, the platoon's signals, the background rows, delivery)
    and then the SPS step, every draw from `rng` in the reference's order; shared by cv2x_step and
    links_and_sps. Returns (delivered, delay_ms, sinr_db) and sps_advance's six results."""
    n_envs, n = position_m.shape
    fading = rng.exponential(1.0, (n_envs, n, n))
    signal, pair_env, pair_sender, pair_k, bg_env, bg_slot, bg_index = cv2x_signal(
        position_m, shadow_pp_db, fading, resource, active, budget0_db, db_to_neper, exponent, min_dist_m)
    bg_rows = background_rows(rng, bg_env, bg_slot, position_m, tx_x_m, tx_y_m, odometer_m, shadow_bg_db,
                              seen_at_m, std_db, decorrelation_m, budget0_db, db_to_neper, exponent, min_dist_m)
    subframe = np.empty((n_envs, n), dtype=np.int64)
    for e in range(n_envs):
        for i in range(n):
            subframe[e, i] = resource[e, i] // n_subchannels
    u = rng.random((n_envs, n, n))
    delivered, delay_ms, sinr = cv2x_deliver(signal, pair_env, pair_sender, pair_k, bg_index, bg_rows, noise_mw,
                                             per_sinr_db, per_values, subframe, u, processing_ms, subframe_ms)
    sps = sps_advance(rng, active, resource, counter, n_resources, n_cand, keep_probability, reselection_min,
                      reselection_max)
    return (delivered, delay_ms, sinr) + sps


# --------------------------------------------------------------------------- SPS
@numba.njit(**_JIT)
def sps_advance(rng, active, resource, counter, n_resources, n_cand, keep_probability, reselection_min,
                reselection_max):
    """Sps.advance without its crowded branch, drawing from `rng` (numba shares the Generator's stream)
    exactly what the reference draws, in its order.

    Returns (env, tx) of the expired reservations, the index of the moving ones among them, their choices
    and which of those rows are crowded (fewer free resources than candidates: the reference senses
    energies there, which this kernel leaves to the caller, -1 in choice). With no crowded row the new
    resources and counters are written here (done True); otherwise nothing is written past the counters'
    decrement and the draws up to the crowded rows', and the caller finishes (done False).
    """
    n_envs, n_tx = resource.shape
    n_expired = 0
    for e in range(n_envs):
        for t in range(n_tx):
            if active[e, t]:
                counter[e, t] -= 1
                if counter[e, t] <= 0:
                    n_expired += 1
    env = np.empty(n_expired, dtype=np.int64)
    tx = np.empty(n_expired, dtype=np.int64)
    i = 0
    for e in range(n_envs):
        for t in range(n_tx):
            if active[e, t] and counter[e, t] <= 0:
                env[i], tx[i] = e, t
                i += 1
    n_move = 0
    moving = np.zeros(n_expired, dtype=np.bool_)
    for i in range(n_expired):
        if rng.random() >= keep_probability:
            moving[i] = True
            n_move += 1
    movers = np.flatnonzero(moving)
    choice = np.full(n_move, -1, dtype=np.int64)
    crowded = np.zeros(n_move, dtype=np.bool_)
    if n_move:
        # _choose: occupancy of the last interval's reservations, seen alike by every chooser
        # the free resources counted as the reservations land (a resource's first one takes it off the
        # free count), not by a pass over every env's n_resources
        occupancy = np.zeros((n_envs, n_resources), dtype=np.int64)
        n_zero = np.full(n_envs, n_resources, dtype=np.int64)
        for e in range(n_envs):
            for t in range(n_tx):
                if resource[e, t] >= 0:
                    if occupancy[e, resource[e, t]] == 0:
                        n_zero[e] -= 1
                    occupancy[e, resource[e, t]] += 1
        own = np.empty(n_move, dtype=np.int64)
        alone = np.empty(n_move, dtype=np.bool_)
        todo = np.empty(n_move, dtype=np.int64)
        n_todo = 0
        for j in range(n_move):
            e, t = env[movers[j]], tx[movers[j]]
            own[j] = max(resource[e, t], 0)
            alone[j] = resource[e, t] >= 0 and occupancy[e, own[j]] == 1
            if n_zero[e] + alone[j] >= n_cand:
                todo[n_todo] = j
                n_todo += 1
            else:
                crowded[j] = True
        for _ in range(2):  # two blind tries, then the nth free resource
            left = 0
            for i in range(n_todo):
                j = todo[i]
                c = np.int64(rng.random() * n_resources)
                if occupancy[env[movers[j]], c] == (1 if (c == own[j] and alone[j]) else 0):
                    choice[j] = c
                else:
                    todo[left] = j
                    left += 1
            n_todo = left
        for i in range(n_todo):
            j = todo[i]
            e = env[movers[j]]
            n_free = 0
            for k in range(n_resources):
                if occupancy[e, k] == 0 or (k == own[j] and alone[j]):
                    n_free += 1
            nth = np.int64(rng.random() * n_free)
            seen = 0
            for k in range(n_resources):
                if occupancy[e, k] == 0 or (k == own[j] and alone[j]):
                    seen += 1
                    if seen > nth:
                        choice[j] = k
                        break
    if crowded.any():
        return env, tx, movers, choice, crowded, False
    for j in range(n_move):
        resource[env[movers[j]], tx[movers[j]]] = choice[j]
    span = reselection_max - reselection_min + 1
    for i in range(n_expired):  # draw_counters
        counter[env[i], tx[i]] = reselection_min + np.int64(rng.random() * span)
    return env, tx, movers, choice, crowded, True


@numba.njit(**_JIT)
def sps_advance_boxed(rng_box, active, resource, counter, n_resources, n_cand, keep_probability, reselection_min,
                      reselection_max):
    """sps_advance drawing from the stream of an RngBox (the call from Python; cv2x_step calls sps_advance)."""
    return sps_advance(rng_box.rng, active, resource, counter, n_resources, n_cand, keep_probability, reselection_min,
                       reselection_max)
