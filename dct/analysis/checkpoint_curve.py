"""A training run's learning curve from its checkpoint evals: per checkpoint the eval metrics on the training
profiles, the test split and the stress leaders, with the training wall time at which it was written."""

from __future__ import annotations

import math
from pathlib import Path

from dct.analysis.compare import headline_view, split_view
from dct.analysis.loaders import read_metrics, run_recipe
from dct.data.splits import TEST_SPLIT
from dct.record.checkpoint import checkpoint_times
from dct.registry import Run, list_runs

SET_TAG = "checkpoint_set"  # the tag an eval run of a checkpoint set carries (dct/loops/checkpoint_evals.py): its set
EVAL_SET, STRESS_SET = "eval", "stress"
# the curve's sets: the eval set's headline (the recipe's eval profiles: the training profiles in the paper
# recipes), its test split, and the stress leaders' eval run
SETS = ("train", TEST_SPLIT, "stress")


def checkpoint_eval_runs(runs_dir: Path, train_run: Run) -> dict[tuple[int, str], Run]:
    """The newest finished eval run of each (checkpoint step, eval set) that `dct eval --checkpoint` made of
    `train_run` (parent, SET_TAG and run.json `checkpoint`). Where a step has none for the eval set, an
    eval of that one checkpoint on the training run's own recipe (`dct eval --run ID [--checkpoint N]`, a
    sweep's cell) stands in."""
    found: dict[tuple[int, str], Run] = {}
    plain: list[tuple[int, Run]] = []
    for info in list_runs(runs_dir, status="done", kind="eval"):  # newest first: the first one of a key wins
        tag = (info.get("tags") or {}).get(SET_TAG)
        step = info.get("checkpoint")
        if info.get("parent") != train_run.id or not isinstance(step, int):
            continue
        run = Run(Path(runs_dir) / info["id"], info)
        if tag in (EVAL_SET, STRESS_SET):
            found.setdefault((step, tag), run)
        elif tag is None:
            plain.append((step, run))
    own = run_recipe(train_run) if plain else None
    for step, run in plain:
        if (step, EVAL_SET) not in found and own is not None and own.same_experiment(run_recipe(run)):
            found[(step, EVAL_SET)] = run
    return found


def _finite(values) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(v)]


def _mean(values) -> float | None:
    x = _finite(values)
    return sum(x) / len(x) if x else None


def set_summary(view: dict) -> dict:
    """One set's numbers from a metrics.json view (headline or split): per-CAV means as metrics.json has
    them, their mean over every CAV and over CAV2 on, and the worst case over its episodes."""
    agg = view.get("metrics") or {}
    means = lambda name: (agg.get(name) or {}).get("mean") or []  # noqa: E731
    per_episode = lambda name: [v for ep in view.get("per_episode", []) for v in ep["metrics"].get(name) or []]  # noqa: E731
    s_i, jerk, cut = means("string_stability"), means("rms_jerk_mps3"), means("safety_intervention_rate")
    gaps, ttcs = _finite(per_episode("min_gap_m")), _finite(per_episode("min_ttc_s"))
    return {
        "episodes": view.get("episodes", 0),
        "collided_episodes": view.get("collided_episodes", 0),
        "collisions": int(sum(_finite(per_episode("collisions")))),
        "string_stability": s_i,
        "mean_s_i": _mean(s_i),  # over every CAV: the paper's mean (issue 14's bar)
        "mean_s_i_from_cav2": _mean(s_i[1:]),  # CAV2 on: the followers of a follower
        "rms_jerk_mps3": jerk,
        "max_rms_jerk_mps3": max(_finite(jerk), default=None),
        "min_gap_m": min(gaps, default=None),
        "min_ttc_s": min(ttcs, default=None),  # None: no CAV ever closed in on its predecessor
        "safety_cut_share": _mean(cut) if cut else None,  # None: the safety layer was off
    }


def set_views(eval_metrics: dict | None, stress_metrics: dict | None) -> dict[str, dict]:
    """The metrics.json views behind each of SETS that the checkpoint's eval runs hold."""
    views: dict[str, dict] = {}
    if eval_metrics is not None:
        headline = headline_view(eval_metrics)
        if any(ep.get("split") != TEST_SPLIT for ep in headline["per_episode"]):
            views["train"] = headline
        test = split_view(eval_metrics, TEST_SPLIT)
        if test is not None:
            views[TEST_SPLIT] = test
    if stress_metrics is not None:
        views["stress"] = headline_view(stress_metrics)
    return views


def curve_rows(runs_dir: Path, train_run: Run) -> list[dict]:
    """One row per checkpoint of the run's log (and per evaluated step the log no longer holds):
    env steps, training wall time and its source, each set's set_summary, the eval run ids."""
    evals = checkpoint_eval_runs(runs_dir, train_run)
    times = {t.env_steps: t for t in checkpoint_times(train_run)}
    rows = []
    for step in sorted(set(times) | {s for s, _ in evals}):
        runs = {name: evals.get((step, name)) for name in (EVAL_SET, STRESS_SET)}
        metrics = {name: read_metrics(run) if run else None for name, run in runs.items()}
        t = times.get(step)
        rows.append({
            "env_steps": step,
            "wall_s": t.wall_s if t else None,
            "wall_from": t.wall_from if t else "",
            "sets": {k: set_summary(v) for k, v in set_views(metrics[EVAL_SET], metrics[STRESS_SET]).items()},
            "eval_runs": {name: run.id for name, run in runs.items() if run},
        })
    return rows


def worst(row: dict, key: str, pick=max):
    """The worst value of one set_summary field over the row's sets (None where no set has it)."""
    return pick(_finite(s.get(key) for s in row["sets"].values()), default=None)


def collision_free_from(rows: list[dict]) -> int | None:
    """The first env step from which every evaluated checkpoint had no collision in any set (None: the last
    evaluated one collided, or none was evaluated)."""
    evaluated = [r for r in rows if r["sets"]]
    first = None
    for row in evaluated:
        if any(s["collisions"] for s in row["sets"].values()):
            first = None
        elif first is None:
            first = row["env_steps"]
    return first


def first_at_quality(rows: list[dict], bar: float, probe: str = "train", key: str = "mean_s_i") -> dict | None:
    """The first checkpoint whose `probe` set reached mean S_i <= bar without a collision (time to quality)."""
    for row in rows:
        s = row["sets"].get(probe)
        if s and not s["collisions"] and s.get(key) is not None and s[key] <= bar:
            return row
    return None


def curve_png(rows: list[dict], path: str | Path, title: str, dpi: int | None = None) -> Path:
    """S_i (mean over CAV2 on) and the largest per-CAV RMS jerk of each set vs training env steps; a cross
    marks a checkpoint whose set collided; training wall time on the top axis where the run recorded it."""
    import numpy as np

    from dct.analysis.figures import new_figure, save_figure

    fig = new_figure(7.0, 5.2)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for name in SETS:
        pts = [(r["env_steps"], r["sets"][name]) for r in rows if name in r["sets"]]
        for ax, key in ((top, "mean_s_i_from_cav2"), (bottom, "max_rms_jerk_mps3")):
            xy = [(x, s[key]) for x, s in pts if s[key] is not None]
            if not xy:
                continue
            (line,) = ax.plot(*zip(*xy, strict=True), "o-", lw=1.4, ms=4, label=name)
            hit = [(x, s[key]) for x, s in pts if s[key] is not None and s["collisions"]]
            if hit:
                ax.plot(*zip(*hit, strict=True), "x", ms=9, mew=2, color=line.get_color())
    top.set_yscale("log")
    top.set_ylabel("mean S$_i$, CAV2–CAV5")
    bottom.set_ylabel("max RMS jerk, m/s³")
    bottom.set_xlabel("training env steps (× marks a set with a collision)")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    if top.lines:
        top.legend(fontsize=8)
    steps_all = [r["env_steps"] for r in rows]
    if steps_all:  # the axis spans every checkpoint, evaluated or not
        pad = max(1.0, 0.03 * (max(steps_all) - min(steps_all)))
        bottom.set_xlim(min(steps_all) - pad, max(steps_all) + pad)
    # training starts at 0 steps and 0 s: the map from steps to wall time is anchored there
    timed = [(0, 0.0), *sorted((r["env_steps"], r["wall_s"]) for r in rows if r["wall_s"] is not None)]
    if len(timed) >= 2:
        steps, wall_min = np.array(timed, dtype=float).T
        wall_min = np.maximum.accumulate(wall_min / 60.0)  # the clock is monotonic; a resume's jump stays a jump
        axis = top.secondary_xaxis(
            "top", functions=(lambda x: np.interp(x, steps, wall_min), lambda w: np.interp(w, wall_min, steps))
        )
        # ticks at the checkpoints: wall time is not linear in steps, so evenly spaced minutes would collide
        axis.set_xticks(wall_min[1:], [f"{w:.0f}" for w in wall_min[1:]])
        axis.set_xlabel("training wall time, min (as recorded)")
    top.set_title(title, fontsize=9)
    return save_figure(fig, path, dpi)
