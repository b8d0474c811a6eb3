"""The data behind `dct channel`: PDR vs distance, delay histogram, loss per hop and burstiness of a channel."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dct.channel.base import Channel
from dct.channel.factory import make_channel
from dct.core.recipe import Recipe
from dct.core.seeding import rng as stream_rng
from dct.platoon.dynamics import desired_gap_m

PROBE_DISTANCES_M = (5.0, 10.0, 20.0, 30.0, 50.0, 75.0, 100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0,
                     450.0, 500.0)
PDR_EDGES_M = (0.0, 10.0, 20.0, 35.0, 50.0, 75.0, 100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0, 450.0,
               500.0, 550.0)
DELAY_BIN_MS = 10.0


# --------------------------------------------------------------------------- pure statistics
def pdr_by_distance(
    distance_m: np.ndarray, delivered: np.ndarray, edges_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(PDR per distance bin, packets per bin) over links given as matching arrays; nan for empty bins."""
    d = np.asarray(distance_m, dtype=float).ravel()
    ok = np.asarray(delivered, dtype=bool).ravel()
    idx = np.digitize(d, edges_m) - 1
    inside = (idx >= 0) & (idx < len(edges_m) - 1)
    n_bins = len(edges_m) - 1
    sent = np.bincount(idx[inside], minlength=n_bins)
    got = np.bincount(idx[inside], weights=ok[inside], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(sent > 0, got / sent, np.nan), sent


def delay_histogram(
    delay_ms: np.ndarray, delivered: np.ndarray, bin_ms: float = DELAY_BIN_MS
) -> tuple[np.ndarray, np.ndarray]:
    """(bin edges ms, counts) of the delays of delivered packets."""
    d = np.asarray(delay_ms, dtype=float)[np.asarray(delivered, dtype=bool)]
    top = bin_ms * (np.ceil(d.max() / bin_ms) + 1) if d.size else bin_ms
    edges = np.arange(0.0, top + 0.5 * bin_ms, bin_ms)
    counts, _ = np.histogram(d, bins=edges)
    return edges, counts


def hop_masks(n_vehicles: int) -> list[np.ndarray]:
    """For k = 1..N-1, the (N, N) mask of platoon links spanning k hops (both directions)."""
    i = np.arange(n_vehicles)
    hops = np.abs(i[:, None] - i[None, :])
    return [hops == k for k in range(1, n_vehicles)]


def loss_by_hop(delivered: np.ndarray) -> np.ndarray:
    """(N-1,) loss rate of the k-hop links, from delivered (T, E, N, N)."""
    n = delivered.shape[-1]
    return np.array([1.0 - delivered[..., m].mean() for m in hop_masks(n)])


def loss_runs(lost: np.ndarray) -> np.ndarray:
    """Lengths of every run of consecutive losses, from lost (T, L): time first, one column per link."""
    cols = np.asarray(lost, dtype=np.int8).T  # (L, T)
    padded = np.pad(cols, ((0, 0), (1, 1)))
    change = np.diff(padded, axis=1).ravel()
    starts = np.flatnonzero(change == 1)
    ends = np.flatnonzero(change == -1)  # runs in row-major order, so starts and ends pair up
    return ends - starts


def mean_burst_length(lost: np.ndarray) -> float:
    """Mean length (steps) of runs of consecutive losses over all links of lost (T, ...); nan if none."""
    runs = loss_runs(np.asarray(lost).reshape(lost.shape[0], -1))
    return float(runs.mean()) if runs.size else float("nan")


# --------------------------------------------------------------------------- driving a channel
@dataclass(frozen=True)
class ChannelRun:
    """Everything a channel produced over a run: arrays (T, E, N, N) [sender][receiver]."""

    delivered: np.ndarray
    delay_ms: np.ndarray
    distance_m: np.ndarray
    sinr_db: np.ndarray | None


def run_channel(channel: Channel, position_m: np.ndarray, rng: np.random.Generator) -> ChannelRun:
    """Drive `channel` along positions (T, E, N) and collect its outcomes."""
    n_steps, n_envs, n = position_m.shape
    channel.reset(n_envs, n, rng)
    delivered = np.empty((n_steps, n_envs, n, n), dtype=bool)
    delay_ms = np.empty((n_steps, n_envs, n, n))
    sinr: np.ndarray | None = None
    for t in range(n_steps):
        tx = channel.transmit(t, position_m[t])
        delivered[t], delay_ms[t] = tx.delivered, tx.delay_ms
        if tx.sinr_db is not None:
            if sinr is None:
                sinr = np.full((n_steps, n_envs, n, n), np.nan)
            sinr[t] = tx.sinr_db
    distance_m = np.abs(position_m[:, :, :, None] - position_m[:, :, None, :])
    return ChannelRun(delivered=delivered, delay_ms=delay_ms, distance_m=distance_m, sinr_db=sinr)


def cruise_positions_m(
    offsets_m: np.ndarray, steps: int, n_envs: int, speed_mps: float, dt_s: float
) -> np.ndarray:
    """(T, E, N) positions of vehicles holding fixed offsets behind a leader cruising at `speed_mps`."""
    t_s = dt_s * np.arange(steps)
    pos = speed_mps * t_s[:, None, None] - np.asarray(offsets_m)[None, None, :]
    return np.broadcast_to(pos, (steps, n_envs, len(offsets_m))).copy()


# --------------------------------------------------------------------------- the report
@dataclass(frozen=True)
class ChannelReport:
    """What `dct channel` shows: the channel a recipe's platoon lives in."""

    model: str
    steps: int
    n_envs: int
    speed_mps: float
    gap_m: float  # bumper-to-bumper desired gap at that speed
    background_per_km: float  # per lane (cv2x), 0 otherwise
    hop_distance_m: np.ndarray  # (N-1,) front-to-front distance of a k-hop link
    hop_loss: np.ndarray  # (N-1,) loss rate of k-hop links
    hop_burst_steps: np.ndarray  # (N-1,) mean run of consecutive losses on k-hop links
    loss_rate: float  # all platoon links
    mean_burst_steps: float  # all platoon links
    mean_delay_ms: float  # delivered platoon packets
    delay_edges_ms: np.ndarray
    delay_counts: np.ndarray
    pdr_edges_m: np.ndarray  # PDR curve over every pair of the probe run, binned by distance
    pdr: np.ndarray
    pdr_packets: np.ndarray
    probe_distance_m: np.ndarray  # leader <-> probe links at exact distances
    probe_pdr: np.ndarray

    def pdr_at(self, distance_m: float) -> float:
        """PDR of the leader <-> probe link closest to `distance_m`."""
        return float(self.probe_pdr[np.argmin(np.abs(self.probe_distance_m - distance_m))])


def platoon_offsets_m(recipe: Recipe, speed_mps: float) -> tuple[np.ndarray, float]:
    """Offsets behind the leader of a platoon at its desired CTHP gaps at `speed_mps`, and that gap."""
    p = recipe.platoon
    gap_m = float(desired_gap_m(speed_mps, p))
    return (gap_m + p.length_m) * np.arange(p.n_vehicles), gap_m


def channel_report(
    recipe: Recipe,
    steps: int = 600,
    seed: int = 0,
    n_envs: int = 16,
    speed_mps: float = 8.0,
    probe_distances_m: tuple[float, ...] = PROBE_DISTANCES_M,
) -> ChannelReport:
    """Measure the recipe's channel on its platoon cruising at desired gaps, plus a probe run for PDR(d).

    The platoon run gives per-hop loss, burstiness and delays; the probe run (platoon plus probe
    vehicles at `probe_distances_m` behind the leader, same lane) gives the PDR curve. Both runs see
    the recipe's background traffic.
    """
    dt_s = recipe.platoon.dt_s
    offsets_m, gap_m = platoon_offsets_m(recipe, speed_mps)
    n = len(offsets_m)

    platoon = run_channel(
        make_channel(recipe.channel, dt_s, recipe.sim.background),
        cruise_positions_m(offsets_m, steps, n_envs, speed_mps, dt_s),
        stream_rng(seed, "channel", 0),
    )
    links = ~np.eye(n, dtype=bool)
    lost = ~platoon.delivered
    hop_burst = np.array([mean_burst_length(lost[..., m]) for m in hop_masks(n)])
    edges_ms, counts = delay_histogram(platoon.delay_ms[..., links], platoon.delivered[..., links])
    delays = platoon.delay_ms[..., links][platoon.delivered[..., links]]

    probe_offsets_m = np.concatenate([offsets_m, np.asarray(probe_distances_m, dtype=float)])
    probe = run_channel(
        make_channel(recipe.channel, dt_s, recipe.sim.background),
        cruise_positions_m(probe_offsets_m, steps, n_envs, speed_mps, dt_s),
        stream_rng(seed, "channel", 1),
    )
    m = len(probe_offsets_m)
    probe_links = ~np.eye(m, dtype=bool)
    edges_m = np.asarray(PDR_EDGES_M)
    pdr, packets = pdr_by_distance(
        probe.distance_m[..., probe_links], probe.delivered[..., probe_links], edges_m
    )
    leader_to_probe = probe.delivered[:, :, 0, n:]
    probe_to_leader = probe.delivered[:, :, n:, 0]
    probe_pdr = 0.5 * (leader_to_probe.mean(axis=(0, 1)) + probe_to_leader.mean(axis=(0, 1)))

    return ChannelReport(
        model=recipe.channel.model,
        steps=steps,
        n_envs=n_envs,
        speed_mps=speed_mps,
        gap_m=gap_m,
        background_per_km=recipe.sim.background.per_km if recipe.channel.model == "cv2x" else 0.0,
        hop_distance_m=offsets_m[1:],
        hop_loss=loss_by_hop(platoon.delivered),
        hop_burst_steps=hop_burst,
        loss_rate=float(lost[..., links].mean()),
        mean_burst_steps=mean_burst_length(lost[..., links]),
        mean_delay_ms=float(delays.mean()) if delays.size else float("nan"),
        delay_edges_ms=edges_ms,
        delay_counts=counts,
        pdr_edges_m=edges_m,
        pdr=pdr,
        pdr_packets=packets,
        probe_distance_m=np.asarray(probe_distances_m, dtype=float),
        probe_pdr=probe_pdr,
    )
