"""The report's reward-curve section: each learning method's episode return against training steps,
mean and min-max band over seeds, and the final returns."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dct.analysis.figures import save_figure
from dct.analysis.loaders import train_summaries
from dct.core.recipe import LEARNING_ALGOS
from dct.report.figure import new_figure
from dct.report.labels import METHOD_LABELS
from dct.report.markdown import NOT_RUN, md_table
from dct.report.rows import ReportInputs

CURVE_BINS = 40


def _arrays(steps: Sequence, returns: Sequence) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(steps, float), np.array([np.nan if r is None else r for r in returns], float)


def run_curve(run) -> tuple[np.ndarray, np.ndarray]:
    """A training run's (env steps, mean return) with, for a run that continued a shipped state, the
    curve that state's policy ships before it (what its exported policy's curve.json will hold)."""
    from dct.analysis.plots import reward_curve_data
    from dct.policies.export import training_curve

    if not run.info.get("started_from"):
        return reward_curve_data(train_summaries(run))
    joined = training_curve(run)
    return _arrays([], []) if joined is None else _arrays(joined["env_steps"], joined["mean_return"])


def policy_curve(policy) -> tuple[np.ndarray, np.ndarray] | None:
    """A shipped policy's training curve (curve.json) as reward_curve_data gives a run's; None when it
    ships none or an unreadable one (the report says which)."""
    from dct.core.errors import PolicyError

    try:
        curve = policy.curve()
    except PolicyError:
        return None
    return None if curve is None else _arrays(*curve)


def reward_band(curves: Sequence[tuple[np.ndarray, np.ndarray]], bins: int | None = None):
    """Seeds' (env steps, return) curves -> bin centres, mean over seeds, min and max over seeds of each
    seed's mean return within the bin (bins without data are NaN). Default bins: CURVE_BINS, fewer when
    a seed has few episodes (about two per bin), so the curve has no holes."""
    if bins is None:
        fewest = min((s.size for s, _ in curves), default=0)
        bins = max(1, min(CURVE_BINS, fewest // 2))
    top = max((float(s.max()) for s, _ in curves if s.size), default=0.0)
    if top <= 0:
        return np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0)
    edges = np.linspace(0.0, top, bins + 1)
    per_seed = np.full((len(curves), bins), np.nan)
    for k, (steps, returns) in enumerate(curves):
        idx = np.clip(np.searchsorted(edges, steps, side="right") - 1, 0, bins - 1)
        for b in range(bins):
            sel = returns[(idx == b) & ~np.isnan(returns)]
            if sel.size:
                per_seed[k, b] = sel.mean()
    with np.errstate(all="ignore"):
        ok = ~np.isnan(per_seed)
        count = ok.sum(axis=0)
        mean = np.where(count > 0, np.where(ok, per_seed, 0).sum(axis=0) / np.maximum(count, 1), np.nan)
        low = np.where(count > 0, np.nanmin(np.where(ok, per_seed, np.inf), axis=0), np.nan)
        high = np.where(count > 0, np.nanmax(np.where(ok, per_seed, -np.inf), axis=0), np.nan)
    return (edges[:-1] + edges[1:]) / 2, mean, low, high


def reward_curves_png(series: Sequence[tuple[str, list]], path: Path) -> Path:
    from dct.analysis.plots import symlog_if_wide

    fig = new_figure(6.4, 3.8)
    ax = fig.add_subplot()
    from dct.analysis.palette import looks

    for (label, (x, mean, low, high)), look in zip(series, looks([label for label, _ in series]), strict=True):
        ax.plot(x, mean, lw=1.6, label=label, **look.line())
        ax.fill_between(x, low, high, color=look.color, alpha=0.2, lw=0)
    symlog_if_wide(ax, [low for _, (_, _, low, _) in series])
    ax.set_xlabel("training env steps")
    ax.set_ylabel("episode return (mean over agents)")
    ax.set_title("Average episode reward vs training steps\n(band: min-max over seeds)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def _final_line(label: str, curves: list) -> list[str]:
    """Seeds, mean and range of the final return (last 10 % of each seed's episodes), env steps."""
    tail = [float(np.nanmean(r[-max(1, r.size // 10):])) for _, r in curves]  # fmt: skip
    return [label, str(len(curves)), f"{np.mean(tail):.1f}", f"{min(tail):.1f} .. {max(tail):.1f}",
            f"{max(float(s.max()) for s, _ in curves):,.0f}"]  # fmt: skip


def reward_section(inputs: ReportInputs) -> list[str]:
    out = ["## Reward curves of the learning methods", ""]
    series, finals, uncharted = [], [], []
    for row in inputs.rows:
        if row.method not in LEARNING_ALGOS or not (row.train_runs or row.policies):
            continue
        curves = [run_curve(run) for run in row.train_runs]
        shipped = [policy_curve(p) for p in row.policies]
        curves = [c for c in curves + [c for c in shipped if c is not None] if c[0].size]
        if curves:
            series.append((row.label, reward_band(curves)))
            finals.append(_final_line(row.label, curves))
        if None in shipped:
            uncharted.append(f"{row.label} ({shipped.count(None)} of {len(shipped)})")
    if series:
        reward_curves_png(series, inputs.out_dir / "reward_curves.png")
        out += ["![reward curves](reward_curves.png)", ""]
        out += md_table(["Method", "seeds", "final return (last 10 % of episodes)", "range over seeds",
                         "env steps"], finals)  # fmt: skip
    missing = [METHOD_LABELS[m] for m in LEARNING_ALGOS
               if not any(r.method == m and (r.train_runs or r.policies) for r in inputs.rows)]  # fmt: skip
    if missing:
        out += [f"{', '.join(missing)}: {NOT_RUN}.", ""]
    if uncharted:
        out += [f"No curve for the shipped policies that stand in for trainings and ship no readable curve.json "
                f"(exported before policies carried one, or from a run that logged no episode): "
                f"{', '.join(uncharted)}.", ""]  # fmt: skip
    return out
