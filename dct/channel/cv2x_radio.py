"""C-V2X radio physics as pure functions: path loss, shadowing, fading, noise, SINR and PER (dB/dBm/mW)."""

from __future__ import annotations

import numpy as np

# 190-byte packet, MCS 7 (DESIGN section 6): SINR dB -> packet error rate; linear in between, clipped outside.
PER_SINR_DB = np.array([0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0])
PER_VALUES = np.array([1.0, 0.9, 0.7, 0.4, 0.13, 0.045, 0.017, 0.007, 0.0])

THERMAL_NOISE_DBM_PER_HZ = -174.0
RB_BANDWIDTH_HZ = 180e3
REFERENCE_DISTANCE_M = 1.0
MIN_DISTANCE_M = 1.0  # the log-distance law is meaningless below d0


def path_loss_db(
    distance_m: np.ndarray | float, a0_db: float = 47.86, exponent: float = 2.15, d0_m: float = 1.0
) -> np.ndarray:
    """WINNER+ B1 style log-distance path loss A0 + 10 n log10(d / d0), d clipped at >= 1 m."""
    d = np.maximum(np.asarray(distance_m, dtype=float), MIN_DISTANCE_M)
    return a0_db + 10.0 * exponent * np.log10(d / d0_m)


def noise_floor_dbm(rbs: int = 10, noise_figure_db: float = 9.0) -> float:
    """Thermal noise over `rbs` resource blocks of 180 kHz plus the receiver noise figure, dBm."""
    return THERMAL_NOISE_DBM_PER_HZ + 10.0 * np.log10(rbs * RB_BANDWIDTH_HZ) + noise_figure_db


def per_from_sinr(sinr_db: np.ndarray | float) -> np.ndarray:
    """Packet error rate of a 190-byte packet at `sinr_db` (1 below 0 dB, 0 above 16 dB)."""
    return np.interp(sinr_db, PER_SINR_DB, PER_VALUES)


def dbm_to_mw(dbm: np.ndarray | float) -> np.ndarray:
    return np.power(10.0, np.asarray(dbm, dtype=float) / 10.0)


def mw_to_dbm(mw: np.ndarray | float) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 10.0 * np.log10(mw)


def shadowing_step(
    shadow_db: np.ndarray, travelled_m: np.ndarray, std_db: float, decorrelation_m: float, z: np.ndarray
) -> np.ndarray:
    """AR(1) update of log-normal shadowing in travelled distance (Gudmundson / TR 36.885 A.1.4).

    X_new = a X_old + sqrt(1 - a^2) sigma z with a = exp(-travelled / d_corr); z ~ N(0, 1).
    The stationary law stays N(0, sigma^2) whatever the step lengths.
    """
    a = np.exp(-np.asarray(travelled_m) / decorrelation_m)
    return a * shadow_db + np.sqrt(1.0 - a * a) * std_db * z


def rayleigh_power_gain(shape: int | tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """Rayleigh fading as a power gain: Exp(1), one per packet and link."""
    return rng.exponential(size=shape)


_DB_TO_NEPER = np.log(10.0) / 10.0  # 10^(x/10) = exp(x * this): one exp instead of a power


def rx_power_mw(
    distance_m: np.ndarray,
    shadow_db: np.ndarray | float,
    fading_gain: np.ndarray | float,
    tx_power_dbm: float = 23.0,
    antenna_gain_db: float = 3.0,
    a0_db: float = 47.86,
    exponent: float = 2.15,
) -> np.ndarray:
    """Received power, mW: Tx power + both antenna gains - path loss (d0 = 1 m) - shadowing, x fading.

    Computed as exp(ln 10/10 (P - A0 - X) - n ln d), which equals the dB chain of path_loss_db.
    """
    log_d = np.log(np.maximum(distance_m, MIN_DISTANCE_M))  # d0 = REFERENCE_DISTANCE_M = 1 m
    budget_db = tx_power_dbm + 2.0 * antenna_gain_db - a0_db - np.asarray(shadow_db)
    return fading_gain * np.exp(_DB_TO_NEPER * budget_db - exponent * log_d)


def cochannel_pairs(
    resource: np.ndarray, active: np.ndarray, n_senders: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(env, sender, interferer) index triples: another active transmitter on a sender's resource.

    resource: (E, T) int (-1: none); the first `n_senders` transmitters are the senders of interest.
    """
    same = (resource[:, :n_senders, None] == resource[:, None, :]) & active[:, None, :]  # (E, S, T)
    idx = np.arange(n_senders)
    same[:, idx, idx] = False  # a sender does not interfere with itself
    return np.nonzero(same)


def interference_mw(
    env: np.ndarray, sender: np.ndarray, interferer_rx_mw: np.ndarray, n_envs: int, n_senders: int
) -> np.ndarray:
    """(E, S, R) interference: the sum, per (env, sender), of its co-channel interferers' rows (P, R)."""
    n_rx = interferer_rx_mw.shape[-1]
    flat = (env * n_senders + sender)[:, None] * n_rx + np.arange(n_rx)
    total = np.bincount(flat.ravel(), weights=interferer_rx_mw.ravel(), minlength=n_envs * n_senders * n_rx)
    return total.reshape(n_envs, n_senders, n_rx)


def sinr_db(signal_mw: np.ndarray, interference: np.ndarray | float, noise_mw: float) -> np.ndarray:
    """SINR, dB, of signal / (interference + noise), all in mW."""
    return mw_to_dbm(signal_mw / (interference + noise_mw))


def geometry_sinr_db(
    tx_x_m: np.ndarray, tx_y_m: np.ndarray, resource: np.ndarray, active: np.ndarray, n_rx: int,
    noise_mw: float, shadow_db: np.ndarray | float = 0.0, fading_gain: np.ndarray | float = 1.0,
    **radio: float,
) -> np.ndarray:
    """Resource-level SINR from explicit positions: (E, N, N) [sender][receiver] for the first `n_rx`.

    tx_x_m, tx_y_m, resource, active: (E, T); receivers are the first n_rx transmitters; shadow_db
    and fading_gain broadcast against (E, T, n_rx); `radio` are rx_power_mw's keyword arguments.
    The reference, dense form of what Cv2xChannel computes sparsely.
    """
    dist_m = np.hypot(
        tx_x_m[:, :, None] - tx_x_m[:, None, :n_rx], tx_y_m[:, :, None] - tx_y_m[:, None, :n_rx]
    )
    rx_mw = rx_power_mw(dist_m, shadow_db, fading_gain, **radio) * active[:, :, None]
    idx = np.arange(n_rx)
    rx_mw[:, idx, idx] = 0.0  # a receiver does not hear itself
    env, sender, k = cochannel_pairs(resource, active & (resource >= 0), n_rx)
    interference = interference_mw(env, sender, rx_mw[env, k], tx_x_m.shape[0], n_rx)
    return sinr_db(rx_mw[:, :n_rx, :], interference, noise_mw)


def half_duplex_blocked(subframe: np.ndarray, n: int) -> np.ndarray:
    """(E, N, N) bool [sender][receiver]: receiver r transmits in sender s's subframe, so it hears nothing."""
    sf = subframe[:, :n]
    return sf[:, :, None] == sf[:, None, :]


def receive(sinr: np.ndarray, blocked: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Bernoulli(1 - PER(SINR)) reception given uniforms `u` in [0, 1), nothing where half-duplex blocks."""
    return (u >= per_from_sinr(sinr)) & ~blocked
