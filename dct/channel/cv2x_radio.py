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


def rx_power_mw(
    distance_m: np.ndarray,
    shadow_db: np.ndarray,
    fading_gain: np.ndarray | float,
    tx_power_dbm: float = 23.0,
    antenna_gain_db: float = 3.0,
    a0_db: float = 47.86,
    exponent: float = 2.15,
) -> np.ndarray:
    """Received power, mW: Tx power + both antenna gains - path loss - shadowing, times the fading gain."""
    dbm = tx_power_dbm + 2.0 * antenna_gain_db - path_loss_db(distance_m, a0_db, exponent) - shadow_db
    return dbm_to_mw(dbm) * fading_gain


def sinr_db(
    rx_mw: np.ndarray, resource: np.ndarray, active: np.ndarray, n_senders: int, noise_mw: float
) -> np.ndarray:
    """SINR of every sender -> receiver link when transmitters share resources.

    rx_mw: (E, T, R) received power of transmitter t at receiver r (mW; 0 for the receiver itself);
    resource: (E, T) int, the (subframe, subchannel) each transmitter uses; active: (E, T) bool.
    The first `n_senders` transmitters are the senders of interest; the interference at r for sender s
    is everything other active transmitters radiate on s's resource. Returns (E, S, R) dB.
    """
    res_s = resource[:, :n_senders, None]  # (E, S, 1)
    same = (res_s == resource[:, None, :]) & active[:, None, :]  # (E, S, T)
    idx = np.arange(n_senders)
    same[:, idx, idx] = False  # a sender does not interfere with itself
    interference_mw = np.matmul(same.astype(float), rx_mw)  # (E, S, R)
    signal_mw = rx_mw[:, :n_senders, :]
    return mw_to_dbm(signal_mw / (interference_mw + noise_mw))


def half_duplex_blocked(subframe: np.ndarray, n: int) -> np.ndarray:
    """(E, N, N) bool [sender][receiver]: receiver r transmits in sender s's subframe, so it hears nothing."""
    sf = subframe[:, :n]
    return sf[:, :, None] == sf[:, None, :]


def receive(
    sinr: np.ndarray, blocked: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """Bernoulli(1 - PER(SINR)) reception given uniforms `u`, nothing where half-duplex blocks it."""
    return (u >= per_from_sinr(sinr)) & ~blocked
