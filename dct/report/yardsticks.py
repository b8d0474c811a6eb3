"""The yardstick table: every contender beside lqr-cacc, dmpc-cacc and the oracles, as records, then Markdown/PNG.

`yardstick_records` computes plain records (one per method row: seed-level estimates per split, the gap
to the preview bound, the secondary CAV2-5 mean, jerk, safety); `render_markdown` and `render_figure`
draw them. Tests and the README read the records (or the JSON written beside the page), never the
Markdown.

Statistics: each seed (a shipped policy's training seed; for a classical controller, an eval channel
seed) is one run of the score matrix and each eval episode (profile x eval seed) one task, so the
interval is a stratified bootstrap over seeds where a method has several and over episodes where it has
one (dct.analysis.stats).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from dct.analysis.bound import TEST, TRAIN, gap_to_bound
from dct.analysis.stats import bootstrap_aggregate
from dct.methods import BOUND, METHODS, label
from dct.policies.catalog import family_name  # policies differing only in -sN are one row

SPLITS = (TRAIN, TEST)


@dataclass(frozen=True)
class SplitFigures:
    """One method on one split: all-CAV mean S_i with its 95 % interval, and the rest of the row."""

    episodes: int
    s_all: float
    s_lo: float
    s_hi: float
    s_cav2_5: float  # secondary: CAV2 onwards (can be gamed by sacrificing CAV1)
    per_seed: list[float]
    gap_to_bound: float | None
    worst_jerk_mps3: float  # mean over episodes of the episode's largest per-CAV RMS jerk
    min_gap_m: float
    collisions: int
    episode_s: dict[str, float] = field(default_factory=dict)  # "profile|seed" -> all-CAV S_i, mean over seeds


@dataclass(frozen=True)
class YardstickRecord:
    """One table row: a method (a recipe, the yardsticks' defaults, or a family of shipped policies)."""

    row: str
    method: str
    kind: str  # oracle | yardstick | learned | classical
    information: str
    sources: list[str]
    run_ids: list[str]
    seeds: int
    splits: dict[str, SplitFigures] = field(default_factory=dict)


def kind_of(method: str) -> str:
    """oracle | yardstick | learned | classical, from the method registry."""
    m = METHODS[method]
    return "oracle" if m.oracle else "yardstick" if m.yardstick else "learned" if m.learns else "classical"


def _episode_scores(metrics: dict, split: str) -> tuple[list[str], list[float], list[float], list[float], list[float], int]:
    """Per episode of one split: keys, all-CAV S_i, CAV2-5 S_i, worst-CAV RMS jerk, min gap; and collisions."""
    keys, s_all, s_rest, jerk, gap, hits = [], [], [], [], [], 0
    for ep in metrics.get("per_episode") or []:
        if (ep.get("split") or TRAIN) != split:
            continue
        m = ep["metrics"]
        s = [math.inf if v is None else v for v in m["string_stability"]]
        keys.append(f"{ep['profile']}|{ep['seed']}")
        s_all.append(float(np.mean(s)))
        s_rest.append(float(np.mean(s[1:])) if len(s) > 1 else math.nan)
        jerk.append(max(v for v in m.get("rms_jerk_mps3") or [math.nan] if v is not None))
        gap.append(min(v for v in m.get("min_gap_m") or [math.nan] if v is not None))
        hits += int(ep.get("collided") or 0)
    return keys, s_all, s_rest, jerk, gap, hits


@dataclass(frozen=True)
class RowRuns:
    """The eval runs of one table row: which method, what it senses, and each run's (source, id, metrics.json)."""

    method: str
    information: str
    runs: list[tuple[str, str, dict]]


def yardstick_records(evaluated: Sequence[tuple[object, object, dict]]) -> list[YardstickRecord]:
    """Records from dct.loops.yardsticks.evaluate_contenders' (contender, run, metrics.json) triples."""
    groups: dict[str, RowRuns] = {}
    for c, run, metrics in evaluated:
        row = row_name(c)
        if row not in groups:
            method = c.recipe.algo.name
            groups[row] = RowRuns(method, c.recipe.senses, [])
        groups[row].runs.append((c.source, run.id, metrics))
    return sort_records(records_of(groups))


def split_figures(metrics_list: Sequence[dict], split: str) -> SplitFigures | None:
    """One row's figures on one split from its runs' metrics.json (each run one seed), the gap to the
    bound left unset; None when the first run has no episode of that split."""
    per = [_episode_scores(metrics, split) for metrics in metrics_list]
    if not per or not per[0][0]:
        return None
    keys = per[0][0]
    matrix = np.array([[dict(zip(p[0], p[1], strict=True)).get(k, math.nan) for k in keys] for p in per])
    rest = np.array([[dict(zip(p[0], p[2], strict=True)).get(k, math.nan) for k in keys] for p in per])
    # one seed: its episodes are the resampled runs (one task); several: seeds within each episode
    est = bootstrap_aggregate(matrix.T if len(per) == 1 else matrix)
    return SplitFigures(
        episodes=len(keys), s_all=est.value, s_lo=est.lo, s_hi=est.hi,
        s_cav2_5=float(np.nanmean(rest)), per_seed=[float(np.nanmean(r)) for r in matrix],
        gap_to_bound=None, worst_jerk_mps3=float(np.nanmean([np.nanmean(p[3]) for p in per])),
        min_gap_m=float(np.nanmin([np.nanmin(p[4]) for p in per])), collisions=int(sum(p[5] for p in per)),
        episode_s={k: float(v) for k, v in zip(keys, np.nanmean(matrix, axis=0), strict=True)},
    )  # fmt: skip


def records_of(groups: dict[str, RowRuns]) -> list[YardstickRecord]:
    """One record per row, in the order given, each split's gap to the bound filled from the bound's row
    (the registry's bound method) among them."""
    records = []
    for row, g in groups.items():
        splits = {split: f for split in SPLITS if (f := split_figures([m for _, _, m in g.runs], split)) is not None}
        records.append(YardstickRecord(
            row=row, method=g.method, kind=kind_of(g.method), information=g.information,
            sources=[source for source, _, _ in g.runs], run_ids=[rid for _, rid, _ in g.runs], seeds=len(g.runs),
            splits=splits,
        ))  # fmt: skip
    bound = next((r for r in records if r.method == BOUND), None)
    for r in records:  # the gap needs the bound's row, so it is filled once every row is computed
        for split, f in r.splits.items():
            b = bound.splits.get(split) if bound else None
            r.splits[split] = replace(f, gap_to_bound=gap_to_bound(f.s_all, b.s_all if b else None))
    return records


def sort_records(records: Sequence[YardstickRecord]) -> list[YardstickRecord]:
    """Oracles, yardsticks, classical controllers, learners; within each, best all-CAV S_i first."""
    order = {"oracle": 0, "yardstick": 1, "classical": 2, "learned": 3}
    return sorted(records, key=lambda r: (order[r.kind], r.splits.get(TEST, r.splits.get(TRAIN)).s_all if r.splits else 0))


def row_name(c) -> str:
    """A contender's row label: `LQR-CACC (default weights)`, `PATH CACC: paper-path-cacc-tuned`."""
    if c.source == "default":
        return label(c.recipe.algo.name) + ("" if METHODS[c.recipe.algo.name].oracle else " (default weights)")
    if c.policy is not None:
        return f"{label(c.recipe.algo.name)}: {family_name(c.source)}"
    return f"{label(c.recipe.algo.name)}: {c.recipe.name}"


def _fmt(x: float | None, digits: int = 4) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _gap(f: SplitFigures | None) -> str:
    return "—" if f is None or f.gap_to_bound is None else f"{100 * f.gap_to_bound:+.1f} %"


def _interval(f: SplitFigures) -> str:
    if not (math.isfinite(f.s_lo) and math.isfinite(f.s_hi)) or f.s_lo == f.s_hi:
        return _fmt(f.s_all)
    return f"{_fmt(f.s_all)} [{_fmt(f.s_lo)}, {_fmt(f.s_hi)}]"


def summary_lines(records: Sequence[YardstickRecord], split: str = TEST) -> list[str]:
    """Plain sentences on where the methods stand (the page's first lines; generated, never typed)."""
    have = [r for r in records if split in r.splits]
    deployable = [r for r in have if r.kind != "oracle"]
    if not deployable:
        return []
    best = min(deployable, key=lambda r: r.splits[split].s_all)
    lines = []
    learned = [r for r in deployable if r.kind == "learned"]
    yard = [r for r in deployable if r.kind == "yardstick"]
    if learned and yard:
        best_learned = min(learned, key=lambda r: r.splits[split].s_all)
        best_yard = min(yard, key=lambda r: r.splits[split].s_all)
        lf, yf = best_learned.splits[split], best_yard.splits[split]
        diff = paired_difference(lf, yf)
        if diff is None:
            verdict = f"**{best_learned.row} and {best_yard.row} ran on different episodes**: no paired comparison"
        elif diff.lo > 0:
            verdict = f"**No learned method beats {best_yard.row}**: the best, {best_learned.row}, is worse"
        elif diff.hi < 0:
            verdict = f"**{best_learned.row} beats {best_yard.row}**"
        else:
            verdict = f"**{best_learned.row} and {best_yard.row} are not separated**"
        if diff is not None:
            verdict += (f" (all-CAV mean S_i on the {split} split: {_fmt(lf.s_all)} against {_fmt(yf.s_all)}; paired "
                        f"difference over the same {lf.episodes} episodes {diff.value:+.4f} [{diff.lo:+.4f}, {diff.hi:+.4f}])")  # fmt: skip
        lines.append(verdict + ".")
    g = best.splits[split].gap_to_bound
    lines.append(f"The best deployable method on the {split} split is {best.row} at {_fmt(best.splits[split].s_all)}"
                 + (f", {100 * g:.1f} % above the perfect-preview bound." if g is not None else "."))  # fmt: skip
    for r in deployable:
        g = r.splits[split].gap_to_bound
        if g is not None:
            lines.append(f"- {r.row}: {100 * g:.1f} % above the bound.")
    return lines


def paired_difference(a: SplitFigures, b: SplitFigures):
    """Mean over shared episodes of a's S_i minus b's, with a 95 % bootstrap interval over episodes (the same
    leaders and channel draws on both sides, so the per-episode differences carry the comparison); None
    when the two share no episode."""
    keys = sorted(set(a.episode_s) & set(b.episode_s))
    if not keys:
        return None
    d = np.array([[a.episode_s[k] - b.episode_s[k]] for k in keys])
    return bootstrap_aggregate(d)


def render_markdown(records: Sequence[YardstickRecord], *, title: str, command: str, episodes_note: str) -> str:
    """The results page: summary, the table (headline: all CAVs; CAV2-5 secondary), how to regenerate."""
    out = [f"# {title}", "", "Generated by this command; rerun it to regenerate the page (evaluations already in "
           "the registry are reused):", "", "```", command, "```", "", episodes_note, ""]  # fmt: skip
    out += summary_lines(records) + [""]
    out += ["Intervals: a stratified bootstrap over seeds within each episode where a method has several seeds, "
            "over episodes where it has one (so a one-seed row's interval is the spread of the leaders, not of "
            "the method). Comparisons between two methods use the paired per-episode difference. Worst-CAV RMS "
            "jerk: each episode's largest per-CAV RMS jerk, averaged over episodes.", ""]
    header = ["Method", "kind", "information", "seeds", "S_i all CAVs, train [95 % CI]", "gap to bound, train",
              "S_i all CAVs, test [95 % CI]", "gap to bound, test", "S_i CAV2–5, test (secondary)", "worst-CAV RMS jerk, test [m/s³]",
              "min gap, test [m]", "collisions"]  # fmt: skip
    lines = []
    for r in records:
        tr, te = r.splits.get(TRAIN), r.splits.get(TEST)
        lines.append([
            r.row, r.kind, r.information, str(r.seeds), _interval(tr) if tr else "—", _gap(tr),
            _interval(te) if te else "—", _gap(te),
            _fmt(te.s_cav2_5) if te else "—", _fmt(te.worst_jerk_mps3, 3) if te else "—",
            _fmt(te.min_gap_m, 2) if te else "—", str(sum(f.collisions for f in r.splits.values())),
        ])  # fmt: skip
    out += ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(c.replace("|", "\\|") for c in line) + " |" for line in lines]
    out += ["", "Per seed (all-CAV mean S_i, test split):", ""]
    for r in records:
        te = r.splits.get(TEST)
        if te and r.seeds > 1:
            out.append(f"- {r.row}: " + ", ".join(f"{s} {_fmt(v)}" for s, v in zip(r.sources, te.per_seed, strict=True)))
    out += ["", "![gap to the preview bound](gap_to_bound.png)", ""]
    return "\n".join(out)


def render_figure(records: Sequence[YardstickRecord], path, split: str = TEST):
    """Horizontal bars: each method's gap to the preview bound on `split`, with its interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dct.analysis.figures import save_figure

    rows = [r for r in records if split in r.splits and r.splits[split].gap_to_bound is not None]
    rows = sorted(rows, key=lambda r: r.splits[split].s_all, reverse=True)
    fig, ax = plt.subplots(figsize=(8, 0.45 * len(rows) + 1.5), layout="constrained")
    colors = {"oracle": "0.5", "yardstick": "tab:blue", "classical": "tab:green", "learned": "tab:red"}
    for k, r in enumerate(rows):
        f = r.splits[split]
        base = f.s_all / (1.0 + f.gap_to_bound)
        lo, hi = 100 * (f.s_lo / base - 1.0), 100 * (f.s_hi / base - 1.0)
        ax.barh(k, 100 * f.gap_to_bound, color=colors[r.kind])
        if math.isfinite(lo) and math.isfinite(hi):
            ax.plot([lo, hi], [k, k], color="black", linewidth=1.2)
    ax.set_yticks(range(len(rows)), [r.row for r in rows])
    ax.set_xlabel(f"gap to the perfect-preview bound, all-CAV mean S_i, {split} split [%]")
    ax.set_title("Distance to the optimal-control bound (lower is better)")
    save_figure(fig, path)
    plt.close(fig)
    return path
