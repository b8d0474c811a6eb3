"""Matplotlib figures: metric bars, velocity/acceleration traces, reward curves, heatmap (format from the suffix)."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dct.analysis.episodes import EpisodeTrace
from dct.analysis.figures import new_figure, save_figure
from dct.analysis.heatmap import heatmap_png, vehicle_labels
from dct.analysis.metrics import METRICS, cav_labels
from dct.analysis.palette import looks

__all__ = [
    "episode_caption",
    "heatmap_png",
    "metric_bars_png",
    "reward_curve_data",
    "reward_curve_png",
    "smooth",
    "traces_png",
]



def _zoom_band(low: np.ndarray, high: np.ndarray) -> tuple[float, float] | None:
    """y limits around the bars' values (with error bars) when they all lie in a band narrower than half
    their magnitude on one side of 0; None: bars from 0 show the differences well enough."""
    low, high = low[np.isfinite(low)], high[np.isfinite(high)]
    if low.size == 0:
        return None
    lo, hi = float(low.min()), float(high.max())
    if lo <= 0 or hi - lo >= 0.5 * hi:
        return None
    pad = 0.15 * max(hi - lo, 1e-6 * hi)
    return max(lo - pad, 0.0), hi + pad


def metric_bars_png(
    runs: Sequence[tuple[str, dict]],
    path: str | Path,
    metrics: Sequence[str] = ("string_stability", "comfort"),
    dpi: int | None = None,
) -> Path:
    """Grouped per-CAV bars (one colour per run, 95 % CI error bars), one panel per metric.

    A panel whose values sit in a narrow band far from 0 (comfort: 0.97..0.99) gets a y axis around
    that band, not from 0, so the differences between runs show; its title says so.
    """
    n_cavs = max((len(rm.get("cavs", [])) for _, rm in runs), default=0)
    fig = new_figure(4.2 * len(metrics), 3.5)
    x = np.arange(n_cavs)
    width = 0.8 / max(len(runs), 1)
    styles = looks([label for label, _ in runs])
    for p, name in enumerate(metrics):
        ax = fig.add_subplot(1, len(metrics), p + 1)
        lows, highs = [], []
        for k, (label, rm) in enumerate(runs):
            cell = rm.get("metrics", {}).get(name, {})
            mean = np.array([np.nan if v is None else v for v in cell.get("mean", [])], float)
            ci = np.array([0.0 if v is None else v for v in cell.get("ci95", [])], float)
            mean = np.pad(mean, (0, n_cavs - mean.size), constant_values=np.nan)
            ci = np.pad(ci, (0, n_cavs - ci.size))
            ax.bar(x + (k - (len(runs) - 1) / 2) * width, mean, width, yerr=ci, capsize=2, label=label,
                   **styles[k].bar())
            lows.append(mean - ci)
            highs.append(mean + ci)
        spec = METRICS.get(name)
        band = _zoom_band(np.concatenate(lows) if lows else np.zeros(0), np.concatenate(highs) if highs else np.zeros(0))
        if band is not None:
            ax.set_ylim(*band)
        ax.set_title((spec.label if spec else name) + ("\n(axis not from 0)" if band is not None else ""),
                     fontsize=10)
        ax.set_xticks(x, cav_labels(n_cavs))
        if spec and spec.unit:
            ax.set_ylabel(spec.unit)
        ax.grid(axis="y", alpha=0.3)
    if runs:
        fig.legend(*ax.get_legend_handles_labels(), loc="outside upper center", fontsize=8,
                   ncol=legend_columns([label for label, _ in runs], fig.get_figwidth()))
    return save_figure(fig, path, dpi)


def legend_columns(labels: Sequence[str], width_in: float, fontsize: float = 8.0) -> int:
    """As many legend columns as fit across `width_in` inches: each entry takes its handle, padding
    and about 0.6 em per character of the longest label."""
    longest = max((len(label) for label in labels), default=1)
    entry_in = (0.6 * longest + 4.0) * fontsize / 72
    return max(1, min(len(labels), int(width_in * 0.95 // entry_in)))


def episode_caption(tr: EpisodeTrace) -> str:
    """Which logged episode a trace is: env, episode, leader profile and seed."""
    parts = [f"env {tr.env}", f"episode {tr.episode}"]
    if tr.profile:
        parts.append(tr.profile)
    if tr.seed is not None:
        parts.append(f"seed {tr.seed}")
    return ", ".join(parts)


def traces_png(traces: Sequence[tuple[str, EpisodeTrace]], path: str | Path, dpi: int | None = None) -> Path:
    """Speed and acceleration vs time of one episode per run (rows), one line per vehicle incl. the leader;
    each row's title names the run and the episode shown."""
    fig = new_figure(10.0, 2.8 * max(len(traces), 1))
    # one subfigure per run: its title (run and episode, wrapped to the width) spans both panels
    rows = fig.subfigures(max(len(traces), 1), 1, squeeze=False)[:, 0]
    for k, (label, tr) in enumerate(traces):
        names = vehicle_labels(tr.n_vehicles)
        rows[k].suptitle("\n".join(textwrap.wrap(f"{label}: {episode_caption(tr)}", 110)), fontsize=9)
        for c, (field, ylabel) in enumerate(((tr.speed_mps, "speed [m/s]"), (tr.accel_mps2, "accel [m/s²]"))):
            ax = rows[k].add_subplot(1, 2, c + 1)
            for v in range(tr.n_vehicles):
                ax.plot(
                    tr.t_s, field[:, v], lw=1.6 if v == 0 else 1.0, ls="--" if v == 0 else "-", label=names[v]
                )
            ax.set_ylabel(ylabel)
            ax.set_title("velocity" if c == 0 else "acceleration", fontsize=9)
            ax.grid(alpha=0.3)
            if k == len(traces) - 1:
                ax.set_xlabel("time [s]")
            if k == 0 and c == 0:
                ax.legend(fontsize=7, ncol=3)
    return save_figure(fig, path, dpi)


def reward_curve_data(summaries: Sequence[dict]) -> tuple[np.ndarray, np.ndarray]:
    """/train/episode summaries -> (training env steps, mean return over agents), ordered by env steps."""
    steps = np.array([s.get("env_steps", 0) for s in summaries], dtype=np.float64)
    returns = np.array([np.mean(s["returns"]) if s.get("returns") else np.nan for s in summaries], float)
    order = np.argsort(steps, kind="stable")
    return steps[order], returns[order]


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over up to `window` points (shorter at the start), NaNs skipped."""
    ok = ~np.isnan(y)
    csum = np.concatenate([[0.0], np.cumsum(np.where(ok, y, 0.0))])
    ccount = np.concatenate([[0], np.cumsum(ok)])
    hi = np.arange(1, y.size + 1)
    lo = np.maximum(hi - max(int(window), 1), 0)
    count = ccount[hi] - ccount[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (csum[hi] - csum[lo]) / np.maximum(count, 1), np.nan)


def symlog_if_wide(ax, returns: Sequence[np.ndarray], linthresh: float = 100.0) -> bool:
    """A symlog y axis when the returns reach beyond -1e4: a diverged platoon's return is orders of
    magnitude below a tracking one, and on a linear axis the converged part is a flat line at 0."""
    finite = [np.abs(r[np.isfinite(r)]) for r in returns]
    wide = any(f.size and f.max() > 1e4 for f in finite)
    if wide:
        ax.set_yscale("symlog", linthresh=linthresh)
    return wide


def reward_curve_png(
    curves: Sequence[tuple[str, Sequence[dict]]], path: str | Path, window: int | None = None,
    dpi: int | None = None,
) -> Path:
    """Episode return vs training env steps per run: raw points faint, moving average solid."""
    fig = new_figure(6.0, 3.6)
    ax = fig.add_subplot()
    shown = []
    for (label, summaries), look in zip(curves, looks([label for label, _ in curves]), strict=True):
        steps, returns = reward_curve_data(summaries)
        if steps.size == 0:
            continue
        w = window or max(1, steps.size // 20)
        ax.plot(steps, smooth(returns, w), lw=1.6, label=label, **look.line())
        ax.plot(steps, returns, lw=0.6, alpha=0.25, color=look.color)
        shown.append(returns)
    symlog_if_wide(ax, shown)
    ax.set_xlabel("training env steps")
    ax.set_ylabel("episode return (mean over agents)")
    ax.set_title("Average episode reward vs training steps")
    ax.grid(alpha=0.3)
    if curves:
        ax.legend(fontsize=8)
    return save_figure(fig, path, dpi)


def channel_png(report, path: str | Path, title: str = "V2V channel", dpi: int | None = None) -> Path:
    """PDR versus distance and the delay histogram of a ChannelReport (dct channel)."""
    fig = new_figure(9.0, 3.2)
    ax = fig.add_subplot(1, 3, 1)
    ax.plot(report.probe_distance_m, report.probe_pdr, "o-", ms=3, label="leader-probe link")
    centres = 0.5 * (report.pdr_edges_m[1:] + report.pdr_edges_m[:-1])
    ok = report.pdr_packets > 0
    ax.plot(centres[ok], report.pdr[ok], ".", alpha=0.6, label="all pairs (binned)")
    ax.set_xlabel("distance [m]")
    ax.set_ylabel("packet delivery ratio")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax = fig.add_subplot(1, 3, 2)
    widths = np.diff(report.delay_edges_ms)
    total = max(int(report.delay_counts.sum()), 1)
    ax.bar(report.delay_edges_ms[:-1], report.delay_counts / total, width=widths, align="edge")
    ax.set_xlabel("transmission delay [ms]")
    ax.set_ylabel("share of packets")
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(1, 3, 3)
    hops = np.arange(1, len(report.hop_loss) + 1)
    ax.bar(hops, report.hop_loss * 100)
    ax.set_xlabel("platoon link (hops)")
    ax.set_ylabel("loss [%]")
    ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, path, dpi)
