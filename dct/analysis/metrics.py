"""Per-CAV platoon metrics (string stability S_i, comfort G_i, safety; docs/model-choices.md, Metrics) and their CIs."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from dct.analysis.episodes import EpisodeTrace
from dct.core.recipe import EvalConfig
from dct.data.splits import TEST_SPLIT, split_of

# Every array function below takes (T, N) arrays over all vehicles (0 = leader) and returns (N-1,)
# values for CAV1..CAV(N-1); NaN means "not defined for this CAV" (reported as None).

# a_norm of the comfort index: the recipe's eval.comfort_norm_mps2 is the one knob (default 0.3 = 3 m/s^3 * 0.1 s,
# the largest comfortable acceleration change in one step); this default serves runs without a recipe
A_NORM_MPS2: float = EvalConfig.model_fields["comfort_norm_mps2"].default
DEFAULT_DT_S = 0.1
SAFETY_ACTIVE_MPS2 = 1e-6  # a smaller change of u is round-off, not an intervention


def _nanmean(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """nanmean without the empty-slice warning (an all-NaN column gives NaN)."""
    ok = ~np.isnan(x)
    count = ok.sum(axis=axis)
    total = np.where(ok, x, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _nanreduce(fn, x: np.ndarray, fill: float) -> np.ndarray:
    """nanmin/nanmax over time; a column without values gives NaN."""
    ok = ~np.isnan(x)
    out = fn(np.where(ok, x, fill), axis=0) if x.shape[0] else np.full(x.shape[1:], np.nan)
    return np.where(ok.any(axis=0), out, np.nan)


def string_stability(
    spacing_error_m: np.ndarray, speed_mps: np.ndarray, weight: np.ndarray | None = None
) -> np.ndarray:
    """Eq. 18: S_i = mean_t s C s^T with s = [spacing error, v_{i-1} - v_i], C = I unless given (2x2)."""
    c = np.eye(2) if weight is None else np.asarray(weight, dtype=np.float64)
    s = np.stack([spacing_error_m[:, 1:], speed_mps[:, :-1] - speed_mps[:, 1:]], axis=-1)  # (T, N-1, 2)
    quad = np.einsum("tik,kl,til->ti", s, c, s)
    return _nanmean(quad)


def comfort(accel_mps2: np.ndarray, a_norm_mps2: float = A_NORM_MPS2) -> np.ndarray:
    """Eq. 19: G_i = 1 - mean_{t=1..T-1} ((acc_t - acc_{t-1}) / a_norm)^2 (T-1 differences)."""
    change = np.diff(accel_mps2[:, 1:], axis=0) / a_norm_mps2
    return 1.0 - _nanmean(change**2)


def rms_spacing_error(spacing_error_m: np.ndarray) -> np.ndarray:
    return np.sqrt(_nanmean(spacing_error_m[:, 1:] ** 2))


def max_abs_spacing_error(spacing_error_m: np.ndarray) -> np.ndarray:
    return _nanreduce(np.max, np.abs(spacing_error_m[:, 1:]), -np.inf)


def min_gap(gap_m: np.ndarray) -> np.ndarray:
    return _nanreduce(np.min, gap_m[:, 1:], np.inf)


def min_time_to_collision(gap_m: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """min_t gap / (v_i - v_{i-1}) over steps where the CAV closes in on its predecessor; inf if it never does."""
    closing = speed_mps[:, 1:] - speed_mps[:, :-1]
    gap = np.maximum(gap_m[:, 1:], 0.0)  # a collision is TTC 0, not a negative time
    with np.errstate(invalid="ignore", divide="ignore"):
        ttc = np.where(closing > 0, gap / np.where(closing > 0, closing, 1.0), np.inf)
    ttc = np.where(np.isnan(ttc), np.inf, ttc)
    return ttc.min(axis=0) if ttc.shape[0] else np.full(ttc.shape[1:], np.inf)


def collisions(gap_m: np.ndarray) -> np.ndarray:
    """Number of collision onsets (gap falls to <= 0) per CAV."""
    hit = gap_m[:, 1:] <= 0  # NaN compares False
    onset = hit & ~np.vstack([np.zeros((1, hit.shape[1]), bool), hit[:-1]])
    return onset.sum(axis=0).astype(np.float64)


def rms_jerk(accel_mps2: np.ndarray, dt_s: float) -> np.ndarray:
    """sqrt(mean_t ((acc_t - acc_{t-1}) / dt)^2), m/s^3."""
    jerk = np.diff(accel_mps2[:, 1:], axis=0) / dt_s
    return np.sqrt(_nanmean(jerk**2))


def l2_string_gain(spacing_error_m: np.ndarray) -> np.ndarray:
    """||e_i||_2 / ||e_{i-1}||_2 along the platoon; NaN for CAV1 (the leader has no spacing error)."""
    e = np.where(np.isnan(spacing_error_m[:, 1:]), 0.0, spacing_error_m[:, 1:])
    norm = np.sqrt((e**2).sum(axis=0))
    gain = np.full(norm.shape, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        gain[1:] = np.where(norm[:-1] > 0, norm[1:] / np.where(norm[:-1] > 0, norm[:-1], 1.0), np.nan)
    return gain


def safety_intervention_rate(safety_delta_mps2: np.ndarray) -> np.ndarray:
    """Share of steps in which the safety layer lowered the CAV's command (by more than 1e-6 m/s^2)."""
    delta = safety_delta_mps2[:, 1:]
    active = np.where(np.isnan(delta), np.nan, (delta < -SAFETY_ACTIVE_MPS2).astype(np.float64))
    return _nanmean(active)


def safety_mean_delta(safety_delta_mps2: np.ndarray) -> np.ndarray:
    """Mean amount (m/s^2, <= 0) the safety layer took off the command in the steps it intervened; NaN if never."""
    delta = safety_delta_mps2[:, 1:]
    return _nanmean(np.where(delta < -SAFETY_ACTIVE_MPS2, delta, np.nan))


def episode_return(reward: np.ndarray) -> np.ndarray:
    """Undiscounted sum of each agent's reward over the episode."""
    return np.where(np.isnan(reward[:, 1:]), 0.0, reward[:, 1:]).sum(axis=0)


@dataclass(frozen=True)
class Metric:
    """A per-CAV metric: how to label it, its unit, which direction is better, how to compute it."""

    name: str
    label: str
    unit: str
    lower_is_better: bool
    compute: Callable[[EpisodeTrace, float, float], np.ndarray]
    requires: str | None = None  # an optional EpisodeTrace field; without it the metric is left out


METRICS: dict[str, Metric] = {
    m.name: m
    for m in (
        Metric("string_stability", "String stability S_i", "", True,
               lambda tr, dt, an: string_stability(tr.spacing_error_m, tr.speed_mps)),
        Metric("comfort", "Driving comfort G_i", "", False, lambda tr, dt, an: comfort(tr.accel_mps2, an)),
        Metric("rms_spacing_error_m", "RMS spacing error", "m", True,
               lambda tr, dt, an: rms_spacing_error(tr.spacing_error_m)),
        Metric("max_abs_spacing_error_m", "Max |spacing error|", "m", True,
               lambda tr, dt, an: max_abs_spacing_error(tr.spacing_error_m)),
        Metric("min_gap_m", "Min gap", "m", False, lambda tr, dt, an: min_gap(tr.gap_m)),
        Metric("min_ttc_s", "Min time-to-collision", "s", False,
               lambda tr, dt, an: min_time_to_collision(tr.gap_m, tr.speed_mps)),
        Metric("collisions", "Collisions", "", True, lambda tr, dt, an: collisions(tr.gap_m)),
        Metric("rms_jerk_mps3", "RMS jerk", "m/s³", True, lambda tr, dt, an: rms_jerk(tr.accel_mps2, dt)),
        Metric("l2_gain", "L2 string gain", "", True, lambda tr, dt, an: l2_string_gain(tr.spacing_error_m)),
        Metric("episode_return", "Episode return", "", False, lambda tr, dt, an: episode_return(tr.reward)),
        Metric("safety_intervention_rate", "Safety interventions", "", True,
               lambda tr, dt, an: safety_intervention_rate(tr.safety_delta_mps2), "safety_delta_mps2"),
        Metric("safety_mean_delta_mps2", "Safety mean cut of u", "m/s²", False,
               lambda tr, dt, an: safety_mean_delta(tr.safety_delta_mps2), "safety_delta_mps2"),
    )
}  # fmt: skip


def cav_labels(n_cavs: int) -> list[str]:
    return [f"CAV{i}" for i in range(1, n_cavs + 1)]


def infer_dt_s(trace: EpisodeTrace) -> float:
    """The step length from the logged times (median difference); DEFAULT_DT_S if under two steps."""
    if trace.n_steps < 2:
        return DEFAULT_DT_S
    dt = float(np.median(np.diff(trace.t_s)))
    return dt if dt > 0 else DEFAULT_DT_S


def _json_list(values: np.ndarray) -> list[float | None]:
    # inf (e.g. a TTC when never closing) is not JSON; it is reported as None like any undefined value
    return [float(v) if math.isfinite(v) else None for v in np.asarray(values, dtype=np.float64)]


def episode_metrics(
    trace: EpisodeTrace, dt_s: float | None = None, a_norm_mps2: float = A_NORM_MPS2
) -> dict[str, list[float | None]]:
    """Every METRICS entry for CAV1..CAV(N-1) of one episode; None where undefined (or infinite)."""
    dt = infer_dt_s(trace) if dt_s is None else dt_s
    return {
        name: _json_list(m.compute(trace, dt, a_norm_mps2))
        for name, m in METRICS.items()
        if m.requires is None or getattr(trace, m.requires) is not None
    }


# Two-sided 95 % Student-t critical values t_{0.975, df} for df = 1..30.
_T975 = (
    12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281,
    2.2010, 2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860,
    2.0796, 2.0739, 2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423,
)  # fmt: skip
_Z975 = 1.959964


def t_critical_95(df: int) -> float:
    """t_{0.975, df}: table up to 30, Cornish-Fisher expansion beyond (-> 1.96; error < 1e-3)."""
    if df < 1:
        raise ValueError("df must be >= 1")
    if df <= len(_T975):
        return _T975[df - 1]
    z = _Z975
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def mean_ci95(values: Iterable[float | None]) -> tuple[float | None, float | None, int]:
    """Mean, 95 % CI half-width (t over the sample) and count of the finite values; None where undefined."""
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if x.size == 0:
        return None, None, 0
    mean = float(x.mean())
    if x.size == 1:
        return mean, None, 1
    half = t_critical_95(x.size - 1) * float(x.std(ddof=1)) / math.sqrt(x.size)
    return mean, half, int(x.size)


def aggregate(per_episode: Sequence[dict[str, list[float | None]]]) -> dict[str, dict[str, list]]:
    """Per-episode metric dicts (as episode_metrics or EpisodeSummary.metrics) -> mean/ci95/n per CAV."""
    out: dict[str, dict[str, list]] = {}
    names = [n for n in METRICS if any(n in ep for ep in per_episode)]
    names += sorted({n for ep in per_episode for n in ep} - set(names))
    for name in names:
        columns = [ep.get(name) or [] for ep in per_episode]
        n_cavs = max((len(c) for c in columns), default=0)
        cells = [mean_ci95(c[i] if i < len(c) else None for c in columns) for i in range(n_cavs)]
        out[name] = {
            "mean": [c[0] for c in cells],
            "ci95": [c[1] for c in cells],
            "n": [c[2] for c in cells],
        }
    return out


def run_metrics(
    traces: Sequence[EpisodeTrace], dt_s: float | None = None, a_norm_mps2: float = A_NORM_MPS2
) -> dict:
    """Metrics of a set of episodes: per metric and CAV the mean, 95 % CI half-width and count, plus
    each episode's own values. JSON-serialisable (None for undefined)."""
    per_episode = []
    for tr in traces:
        per_episode.append(
            {
                "env": tr.env,
                "episode": tr.episode,
                "profile": tr.profile,
                "split": split_of(tr.profile),
                "seed": tr.seed,
                "length_steps": tr.n_steps,
                "collided": bool(tr.collided.any()),
                "metrics": episode_metrics(tr, dt_s, a_norm_mps2),
            }
        )
    n_cavs = max((tr.n_vehicles - 1 for tr in traces), default=0)
    return episodes_metrics(per_episode, n_cavs, a_norm_mps2)


def headline_episodes(per_episode: Sequence[dict], fallback: bool = True) -> list[dict]:
    """The headline's episodes: the paper's evaluation, every episode outside the test split (all of
    them when there is none and `fallback`, so a test-only run still has a headline)."""
    kept = [ep for ep in per_episode if ep.get("split") != TEST_SPLIT]
    return kept or (list(per_episode) if fallback else [])


def episodes_metrics(per_episode: list[dict], n_cavs: int, a_norm_mps2: float = A_NORM_MPS2) -> dict:
    """run_metrics from episode records (run_metrics' `per_episode`): the headline summary, each split
    apart, and the records; pooling runs is concatenating their records, no episode computed again."""
    return {
        **_summary(headline_episodes(per_episode)),
        "cavs": cav_labels(n_cavs),
        "a_norm_mps2": a_norm_mps2,
        "splits": {s: _summary([ep for ep in per_episode if ep["split"] == s])
                   for s in sorted({ep["split"] for ep in per_episode})},
        "per_episode": per_episode,
    }  # fmt: skip


def pool_run_metrics(parts: Sequence[dict]) -> dict | None:
    """run_metrics of several runs' episodes together (the first run's comfort norm), None for none."""
    if not parts:
        return None
    episodes = [ep for rm in parts for ep in rm.get("per_episode", [])]
    n_cavs = max(len(rm.get("cavs", [])) for rm in parts)
    return episodes_metrics(episodes, n_cavs, parts[0].get("a_norm_mps2", A_NORM_MPS2))


def _summary(episodes: list[dict]) -> dict:
    return {
        "episodes": len(episodes),
        "collided_episodes": sum(ep["collided"] for ep in episodes),
        "metrics": aggregate([ep["metrics"] for ep in episodes]),
    }
