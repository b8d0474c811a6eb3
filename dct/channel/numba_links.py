"""One compiled call for the links and SPS of a C-V2X step whose scene the caller follows (SUMO's background).

With SUMO's background, Cv2xChannel.transmit follows the scene in numpy (vehicles come and go, and a
newcomer's sensing-based choice draws from the stream in between), then evaluates the platoon's links and
advances SPS. Those two parts were about 25 numpy calls and three kernel calls a step, most of an E = 1
step's channel cost; here they are one call. It draws what _links (the reference) and Sps.advance draw,
in their order, and computes with numba_kernels' float expressions, so the numbers are bit-identical
(tests/test_kernel.py's SUMO parity test). Importing this module imports numba: dct.channel.kernel
decides whether to.
"""

from __future__ import annotations

import numba
import numpy as np

from dct.channel.numba_kernels import _ar1_shadow_db, cv2x_deliver, cv2x_signal, sps_advance


@numba.njit(cache=True, nogil=True)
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


@numba.njit(cache=True, nogil=True)
def links_and_sps(rng_box, position_m, tx_x_m, tx_y_m, active, shadow_pp_db, odometer_m, shadow_bg_db, seen_at_m,
                  resource, counter, n_subchannels, std_db, decorrelation_m, budget0_db, db_to_neper, exponent,
                  min_dist_m, noise_mw, per_sinr_db, per_values, processing_ms, subframe_ms, n_resources, n_cand,
                  keep_probability, reselection_min, reselection_max):
    """Cv2xChannel._links then NumbaSps.advance's kernel, on the scene of this step (tx_x_m, tx_y_m, active
    (E, T), the platoon first; shadow_pp_db already advanced). shadow_bg_db, seen_at_m, resource and counter
    are updated in place. Returns (delivered, delay_ms, sinr_db), each (E, N, N), then sps_advance's six
    results (done False: the caller senses the crowded reselections, NumbaSps.settle)."""
    rng = rng_box.rng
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
