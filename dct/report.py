"""The report of one or more sweeps: Markdown with the paper's tables and small PNG figures."""

from __future__ import annotations

import datetime as dt
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dct.analysis.compare import (
    compare_data,
    format_cell,  # the exact cell format `dct compare` prints
)
from dct.errors import DctError, RunNotFound
from dct.loaders import ADJACENCY, load_traces, run_label, run_recipe, traces_metrics
from dct.recipe import LEARNING_ALGOS, Recipe
from dct.registry import Run, find_run
from dct.sweep import SweepState, format_value, open_sweep

METHODS = ("dct-marl", "dec-marl", "leb-marl", "d3pg", "dwoc", "acc", "path-cacc", "ploeg-cacc")
METHOD_LABELS = {
    "dct-marl": "DCT-MARL", "dec-marl": "DEC-MARL", "leb-marl": "LEB-MARL", "d3pg": "D3PG", "dwoc": "DWOC",
    "acc": "ACC", "path-cacc": "PATH CACC", "ploeg-cacc": "Ploeg CACC",
}  # fmt: skip
# The paper's Table II compares DCT-MARL with DWOC and D3PG (the classical anchors join it here);
# Table III compares it with the MARL baselines.
TABLE_II = ("dct-marl", "d3pg", "dwoc", "acc", "path-cacc", "ploeg-cacc")
TABLE_III = ("dct-marl", "dec-marl", "leb-marl")
PAPER_S = {
    "dwoc": (0.109, 0.177, 0.266, 0.295, 0.312), "d3pg": (0.097, 0.141, 0.154, 0.258, 0.221),
    "dct-marl": (0.086, 0.097, 0.088, 0.112, 0.103), "dec-marl": (0.114, 0.138, 0.167, 0.248, 0.279),
    "leb-marl": (0.103, 0.125, 0.134, 0.197, 0.221),
}  # fmt: skip
PAPER_G = {
    "dwoc": (0.512, 0.404, 0.358, 0.329, 0.302), "d3pg": (0.643, 0.616, 0.592, 0.571, 0.548),
    "dct-marl": (0.827, 0.816, 0.797, 0.771, 0.775), "dec-marl": (0.681, 0.628, 0.538, 0.516, 0.505),
    "leb-marl": (0.739, 0.712, 0.6358, 0.673, 0.629),
}  # fmt: skip
PAPER_DECISION_MS = 6.0  # 3.7 s per 600-step simulation on a 2.0 GHz quad-core i5 (paper sec. VI-B)
ALL_METRICS = ("string_stability", "comfort", "rms_spacing_error_m", "min_gap_m", "rms_jerk_mps3", "collisions")
CURVE_BINS = 40
NOT_RUN = "not run"


# --------------------------------------------------------------------------- what the sweeps hold
@dataclass
class Row:
    """One row of the tables: a method (and any non-seed axis values) pooled over seeds x episodes."""

    key: str
    method: str
    label: str
    eval_runs: list[Run] = field(default_factory=list)
    train_runs: list[Run] = field(default_factory=list)
    metrics: dict | None = None  # run_metrics over every episode of eval_runs
    per_run: list[tuple[str, dict]] = field(default_factory=list)  # (run label as `dct compare`, metrics)
    trace: object | None = None  # one episode on the held-in profile, for the traces figure




def _find(runs_dir: Path, run_id: str | None) -> Run | None:
    if not run_id:
        return None
    try:
        return find_run(runs_dir, run_id)
    except RunNotFound:
        return None


def _method_of(state: SweepState, cell: dict) -> str:
    algo = state.recipes(cell["key"])[1].get("algo") or {}
    return algo.get("name", "?") if isinstance(algo, dict) else "?"


def _row_key(state: SweepState, cell: dict, method: str, several: bool) -> tuple[str, str]:
    """(key, label): the method plus every axis value except seed and algo; the sweep when several."""
    extra = {k: v for k, v in {**cell["values"], **cell["eval_values"]}.items() if k not in ("seed", "algo")}
    parts = [f"{k}={format_value(v)}" for k, v in extra.items()]
    if several:
        parts.insert(0, state.spec.name)
    base = METHOD_LABELS.get(method, method)
    suffix = f" ({', '.join(parts)})" if parts else ""
    return f"{method}|{'|'.join(parts)}", base + suffix


def collect_rows(states: Sequence[SweepState], runs_dir: Path) -> list[Row]:
    """Rows of the tables from the `tables` sweeps: every method of recipes/paper/ appears (empty
    rows are "not run"), then any other method or condition found."""
    tables = [s for s in states if s.spec.role == "tables"]
    several = len(tables) > 1
    rows: dict[str, Row] = {}
    for state in tables:
        for cell in state.cells:
            method = _method_of(state, cell)
            key, label = _row_key(state, cell, method, several)
            row = rows.setdefault(key, Row(key, method, label))
            if cell["status"] == "done" and (run := _find(runs_dir, cell["run"])) is not None:
                row.eval_runs.append(run)
            group = state.groups.get(cell["group"], {})
            train = _find(runs_dir, group.get("train_run")) if group.get("learning") else None
            if train is not None and all(t.id != train.id for t in row.train_runs):
                row.train_runs.append(train)
    for method in METHODS:
        if not any(r.method == method for r in rows.values()):
            rows[method] = Row(method, method, METHOD_LABELS[method])
    order = {m: i for i, m in enumerate(METHODS)}
    return sorted(rows.values(), key=lambda r: (order.get(r.method, len(order)), r.key))


def held_in_profile(rows: Sequence[Row]) -> str | None:
    """The first eval profile that is also a training profile (held in), else the first eval profile."""
    for row in rows:
        for run in row.eval_runs:
            recipe = run_recipe(run)
            if recipe is None:
                continue
            for name in recipe.eval.profiles:
                if name in recipe.leader.profiles:
                    return name
            return recipe.eval.profiles[0] if recipe.eval.profiles else None
    return None


def load_row_metrics(rows: Sequence[Row], profile: str | None) -> None:
    """Fill each row's pooled metrics, per-run metrics and one trace (episodes are loaded per row)."""
    for row in rows:
        pooled = []
        for run in row.eval_runs:
            traces, _ = load_traces(run, topics=())
            row.per_run.append((run_label(run), traces_metrics(run, traces)))
            pooled.extend(traces)
            if row.trace is None:
                row.trace = next((t for t in traces if t.profile == profile), traces[0])
        if pooled:
            row.metrics = traces_metrics(row.eval_runs[0], pooled)


# --------------------------------------------------------------------------- Markdown pieces
def _md_table(header: Sequence[str], lines: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in line) + " |" for line in lines]
    return out + [""]


def metric_table(
    rows: Sequence[tuple[str, dict | None]], metrics: Sequence[str], n_cavs: int = 5
) -> list[str]:
    """A Markdown table with the numbers of compare_data (the same cells `dct compare` prints, best
    in bold); a row without metrics reads "not run". `n_cavs`: columns when no row has metrics."""
    present = [(label, m) for label, m in rows if m is not None]
    data = compare_data(present, metrics)
    cavs = data["cavs"] or [f"CAV{i}" for i in range(1, n_cavs + 1)]
    lines = []
    for block in data["metrics"].values():
        arrow = "↓" if block["lower_is_better"] else "↑"
        unit = f" [{block['unit']}]" if block["unit"] else ""
        first = True
        by_label = {r["run"]: (k, r) for k, r in enumerate(block["rows"])}
        for label, m in rows:
            head = f"{block['label']}{unit} {arrow}" if first else ""
            first = False
            if m is None:
                lines.append([head, label, *([NOT_RUN] + [""] * (len(cavs) - 1))])
                continue
            k, r = by_label[label]
            cells = []
            for i, (mean, ci) in enumerate(zip(r["mean"], r["ci95"], strict=True)):
                text = format_cell(mean, ci)
                cells.append(f"**{text}**" if k in block["best"][i] and mean is not None else text)
            lines.append([head, label, *cells])
    return _md_table(["Metric", "Method", *cavs], lines)


def paper_table(methods: Sequence[str]) -> list[str]:
    lines = []
    for name, values in (("String stability S_i ↓", PAPER_S), ("Driving comfort G_i ↑", PAPER_G)):
        first = True
        for m in methods:
            if m in values:
                lines.append([name if first else "", METHOD_LABELS[m], *(f"{v:.3f}" for v in values[m])])
                first = False
    return _md_table(["Metric", "Method (paper)", *(f"CAV{i}" for i in range(1, 6))], lines)


def wins_and_losses(rows: Sequence[Row]) -> list[str]:
    """Per metric and CAV: the best method, and where DCT-MARL stands with its 95 % CI."""
    present = [(r.label, r.metrics) for r in rows if r.metrics is not None]
    dct_rows = [r for r in rows if r.method == "dct-marl" and r.metrics is not None]
    if not dct_rows or len(present) < 2:
        return ["DCT-MARL or every baseline is not run: no comparison.", ""]
    out = []
    data = compare_data(present, ("string_stability", "comfort", "collisions"))
    dct_k = next(k for k, (label, _) in enumerate(present) if label == dct_rows[0].label)
    for block in data["metrics"].values():
        wins, losses = [], []
        for i, cav in enumerate(data["cavs"]):
            best = block["best"][i]
            mine = block["rows"][dct_k]
            if mine["mean"][i] is None or not best:
                continue
            if dct_k in best:
                wins.append(cav)
                continue
            k = best[0]
            other = block["rows"][k]
            overlap = _overlap(mine["mean"][i], mine["ci95"][i], other["mean"][i], other["ci95"][i])
            note = " (95 % CIs overlap)" if overlap else ""
            losses.append(f"{cav} to {other['run']}: {format_cell(other['mean'][i], None)} vs "
                          f"{format_cell(mine['mean'][i], None)}{note}")  # fmt: skip
        out.append(f"- {block['label']}: DCT-MARL best on {', '.join(wins) or 'no CAV'}"
                   + (f"; beaten on {'; '.join(losses)}" if losses else "") + ".")  # fmt: skip
    return out + [""]


def _overlap(m1, c1, m2, c2) -> bool:
    c1, c2 = c1 or 0.0, c2 or 0.0
    return abs(m1 - m2) <= c1 + c2


# --------------------------------------------------------------------------- figures
def _figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def train_summaries(run: Run) -> list[dict]:
    """The /train/episode summaries of every log segment of a training run."""
    from dct.record.reader import iter_messages

    out = []
    for seg in run.log_segments():
        out.extend(msg for _, _, msg in iter_messages(seg, ["/train/episode"]))
    return out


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
    fig = _figure(6.4, 3.8)
    ax = fig.add_subplot()
    for label, (x, mean, low, high) in series:
        (line,) = ax.plot(x, mean, lw=1.6, label=label)
        ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("training env steps")
    ax.set_ylabel("episode return (mean over agents)")
    ax.set_title("Average episode reward vs training steps (band: min-max over seeds)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, format="png")
    return path


def robustness_png(grids: dict[str, dict], path: Path) -> Path:
    """Small multiples, one per method: CAV_N's S_i over loss x delay (log colour), collisions in brackets."""
    from matplotlib.colors import LogNorm

    methods = list(grids)
    cols = min(4, len(methods))
    rows = math.ceil(len(methods) / cols)
    fig = _figure(3.0 * cols, 2.6 * rows)
    values = [v for g in grids.values() for v in g["s"].ravel() if np.isfinite(v) and v > 0]
    norm = LogNorm(vmin=min(values), vmax=max(values)) if values and min(values) < max(values) else None
    image = None
    for k, method in enumerate(methods):
        g = grids[method]
        ax = fig.add_subplot(rows, cols, k + 1)
        image = ax.imshow(np.ma.masked_invalid(g["s"]), cmap="YlOrRd", norm=norm, aspect="auto")
        ax.set_xticks(range(len(g["delays"])), [f"{d:g}" for d in g["delays"]])
        ax.set_yticks(range(len(g["losses"])), [f"{100 * p:g}" for p in g["losses"]])
        ax.set_xlabel("delay [ms]", fontsize=8)
        ax.set_ylabel("loss [%]", fontsize=8)
        ax.set_title(METHOD_LABELS.get(method, method), fontsize=9)
        for i in range(len(g["losses"])):
            for j in range(len(g["delays"])):
                if np.isfinite(g["s"][i, j]):
                    ax.text(j, i, f"{g['s'][i, j]:.2g}\n({int(g['c'][i, j])})", ha="center", va="center",
                            fontsize=6, color="black")  # fmt: skip
    if image is not None:
        fig.colorbar(image, ax=fig.axes, label=f"S of {grids[methods[0]]['cav']} (log)", shrink=0.8)
    fig.savefig(path, format="png")
    return path


# --------------------------------------------------------------------------- robustness grid
def grid_point(recipe: Recipe) -> tuple[float, float] | None:
    """(loss probability, delay ms) of an abstract-channel eval with Bernoulli loss and constant delay,
    no impairment layer; None for any other channel."""
    ch = recipe.channel
    if ch.model != "abstract" or ch.impair.loss.kind != "none" or ch.impair.delay.kind != "none":
        return None
    loss, delay = ch.abstract.loss, ch.abstract.delay
    if loss.kind not in ("bernoulli", "none") or delay.kind not in ("constant", "none"):
        return None
    return (loss.p if loss.kind == "bernoulli" else 0.0, delay.ms if delay.kind == "constant" else 0.0)


def robustness_grids(states: Sequence[SweepState], runs_dir: Path) -> dict[str, dict]:
    """method -> {losses, delays, s (L, D) S of the last CAV, c (L, D) collisions, n episodes, cav}
    from every finished cell of the given sweeps whose eval channel is a grid point."""
    cells: dict[str, dict[tuple[float, float], list[Run]]] = {}
    for state in states:
        for cell in state.cells:
            run = _find(runs_dir, cell["run"]) if cell["status"] == "done" else None
            recipe = run_recipe(run) if run is not None else None
            point = grid_point(recipe) if recipe is not None else None
            if point is not None:
                cells.setdefault(recipe.algo.name, {}).setdefault(point, []).append(run)
    order = {m: i for i, m in enumerate(METHODS)}
    grids = {}
    for method in sorted(cells, key=lambda m: order.get(m, len(order))):
        points = cells[method]
        losses = sorted({p for p, _ in points})
        delays = sorted({d for _, d in points})
        s = np.full((len(losses), len(delays)), np.nan)
        c = np.zeros_like(s)
        n = np.zeros_like(s)
        cav = "CAV?"
        for (p, d), runs in points.items():
            traces = [t for run in runs for t in load_traces(run, topics=())[0]]
            m = traces_metrics(runs[0], traces)
            i, j = losses.index(p), delays.index(d)
            last = m["metrics"]["string_stability"]["mean"][-1] if m["cavs"] else None
            s[i, j] = np.nan if last is None else last
            c[i, j] = sum(sum(v or 0 for v in ep["metrics"]["collisions"]) for ep in m["per_episode"])
            n[i, j] = m["episodes"]
            cav = m["cavs"][-1] if m["cavs"] else cav
        grids[method] = {"losses": losses, "delays": delays, "s": s, "c": c, "n": n, "cav": cav}
    return grids


# --------------------------------------------------------------------------- decision time
def _timing(run: Run) -> dict | None:
    try:
        return json.loads((run.dir / "timing.json").read_text())
    except (OSError, ValueError):
        return None


def decision_time_lines(rows: Sequence[Row]) -> list[str]:
    lines = []
    for row in rows:
        timings = [t for run in row.eval_runs if (t := _timing(run)) and t.get("act_calls")]
        if not timings:
            lines.append([row.label, NOT_RUN, "", "", "", ""])
            continue
        calls = sum(t["act_calls"] for t in timings)
        per_platoon = sum(t["act_per_platoon_step_ms"] * t["act_calls"] for t in timings) / calls
        per_call = sum(t["act_mean_ms"] * t["act_calls"] for t in timings) / calls
        p95 = max(t["act_p95_ms"] for t in timings)
        wall = sum(t["eval_wall_s"] for t in timings) * 1e3 / sum(t["platoon_steps"] for t in timings)
        jobs = max(t.get("parallel_jobs", 1) for t in timings)
        lines.append([row.label, f"{per_platoon:.3f}", f"{per_call:.3f} (p95 {p95:.3f})", f"{wall:.3f}",
                      f"{PAPER_DECISION_MS:g}" if row.method == "dct-marl" else "", str(jobs)])  # fmt: skip
    return _md_table(
        ["Method", "act() per platoon-step [ms]", "act() per call, E platoons [ms]",
         "whole eval per platoon-step [ms]", "paper [ms]", "cells in parallel"], lines,
    )  # fmt: skip


# --------------------------------------------------------------------------- the report
def _status_lines(states: Sequence[SweepState], runs_dir: Path) -> list[str]:
    out = []
    for state in states:
        counts = ", ".join(f"{n} {s}" for s, n in sorted(state.counts().items()))
        out.append(f"- `{state.id}` ({state.spec.role}, {state.data.get('sweep_file')}): "
                   f"{len(state.cells)} cells: {counts}; status {state.data.get('status')}")  # fmt: skip
        overrides = state.spec.overrides
        if overrides:
            out.append(f"  - set for every cell: `{json.dumps(overrides)}`")
        for group, info in state.groups.items():
            if not info.get("learning"):
                continue
            train = _find(runs_dir, info.get("train_run"))
            recipe = run_recipe(train) if train else None
            if train is None:
                out.append(f"  - training {group}: {NOT_RUN}")
                continue
            steps = train.info.get("env_steps")
            total = recipe.train.total_steps if recipe is not None else "?"
            reused = f", reused from sweep {info['reused_from']}" if info.get("reused_from") else ""
            out.append(f"  - training {group}: `{train.id}` {train.status}, {steps} of {total} env steps{reused}")
        for cell in state.cells:
            if cell["status"] != "done":
                out.append(f"  - cell {cell['key']}: {cell['status']}" + (
                    f" ({cell['error']})" if cell.get("error") else ""))  # fmt: skip
    return out + [""]


def _setting_line(rows: Sequence[Row]) -> str:
    for row in rows:
        for run in row.eval_runs:
            r = run_recipe(run)
            if r is not None:
                return (f"Evaluation setting (first run): backend {r.sim.backend}, channel {r.channel.model}, "
                        f"{len(r.eval.profiles)} profile(s) x {len(r.eval.seeds)} seed(s) per run, "
                        f"{r.leader.window_steps}-step episodes.")  # fmt: skip
    return f"Evaluation setting: {NOT_RUN}."


def build_report(sweep_ids: Sequence[str], runs_dir: str | Path, out_dir: str | Path,
                 command: str | None = None) -> tuple[str, dict]:  # fmt: skip
    """The report's Markdown and the data behind its tables (row label -> pooled run_metrics, and
    per-run labels -> run_metrics), writing the PNGs into out_dir."""
    runs_dir, out_dir = Path(runs_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not sweep_ids:
        raise DctError("give at least one sweep id")
    states = [open_sweep(runs_dir, sid) for sid in sweep_ids]
    rows = collect_rows(states, runs_dir)
    profile = held_in_profile(rows)
    load_row_metrics(rows, profile)
    by_method = {m: [r for r in rows if r.method == m] for m in METHODS}
    md: list[str] = ["# DCT-MARL reproduction: results", ""]
    md += ["Produced by these commands (in order):", "", "```"]
    for state in states:
        md += state.data.get("commands") or [f"dct sweep {state.data.get('sweep_file')}"]
    md += [command or f"dct report {' '.join(s.id for s in states)} --out {out_dir}", "```", ""]
    md += [f"Generated {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC. Every number below is mean ± 95 % CI "
           "(Student t) over seeds × eval episodes, computed from the runs' log.mcap files with the "
           "functions `dct compare` uses; a method without finished cells reads \"not run\".", ""]  # fmt: skip
    md += ["## Sweeps and budget", ""] + _status_lines(states, runs_dir) + [_setting_line(rows), ""]

    def rows_for(methods: Sequence[str]) -> list[tuple[str, dict | None]]:
        return [(r.label, r.metrics) for m in methods for r in by_method.get(m, [])]

    n_cavs = max((len(r.metrics["cavs"]) for r in rows if r.metrics), default=5)
    md += ["## Table II: DCT-MARL vs platoon control strategies (per CAV)", ""]
    md += metric_table(rows_for(TABLE_II), ("string_stability", "comfort"), n_cavs)
    md += ["The paper's Table II for reference:", ""] + paper_table(("dwoc", "d3pg", "dct-marl"))
    md += ["## Table III: DCT-MARL vs MARL baselines (per CAV)", ""]
    md += metric_table(rows_for(TABLE_III), ("string_stability", "comfort"), n_cavs)
    md += ["The paper's Table III for reference:", ""] + paper_table(("dec-marl", "leb-marl", "dct-marl"))
    md += ["## Every method and metric", ""]
    md += metric_table([(r.label, r.metrics) for r in rows], ALL_METRICS, n_cavs)
    md += ["## Where DCT-MARL wins and loses", ""] + wins_and_losses(rows)

    present = [(r.label, r.metrics) for r in rows if r.metrics is not None]
    md += ["## Per-CAV comparison figure", ""]
    if present:
        from dct.analysis.plots import metric_bars_png

        metric_bars_png(present, out_dir / "comparison.png")
        md += ["![per-CAV comparison](comparison.png)", ""]
    else:
        md += [NOT_RUN, ""]

    md += ["## Reward curves of the learning methods", ""]
    series, finals = [], []
    for row in rows:
        if row.method not in LEARNING_ALGOS or not row.train_runs:
            continue
        from dct.analysis.plots import reward_curve_data

        curves = [reward_curve_data(train_summaries(run)) for run in row.train_runs]
        curves = [c for c in curves if c[0].size]
        if curves:
            series.append((row.label, reward_band(curves)))
            tail = [float(np.nanmean(r[-max(1, r.size // 10):])) for _, r in curves]  # fmt: skip
            finals.append([row.label, str(len(curves)), f"{np.mean(tail):.1f}",
                           f"{min(tail):.1f} .. {max(tail):.1f}", f"{max(float(s.max()) for s, _ in curves):,.0f}"])  # fmt: skip
    if series:
        reward_curves_png(series, out_dir / "reward_curves.png")
        md += ["![reward curves](reward_curves.png)", ""]
        md += _md_table(["Method", "seeds", "final return (last 10 % of episodes)", "range over seeds",
                         "env steps"], finals)  # fmt: skip
    missing = [METHOD_LABELS[m] for m in LEARNING_ALGOS if not any(r.method == m and r.train_runs for r in rows)]
    if missing:
        md += [f"{', '.join(missing)}: {NOT_RUN}.", ""]

    md += [f"## Velocity and acceleration traces (profile {profile or '?'})", ""]
    traced = [(r.label, r.trace) for r in rows if r.trace is not None]
    if traced:
        from dct.analysis.plots import traces_png

        traces_png(traced, out_dir / "traces.png")
        md += [f"One eval episode per method on the held-in profile {profile} (the first seed's run).", "",
               "![velocity and acceleration](traces.png)", ""]  # fmt: skip
    not_traced = [r.label for r in rows if r.trace is None]
    if not_traced:
        md += [f"{', '.join(not_traced)}: {NOT_RUN}.", ""]

    md += ["## DCT-MARL communication heatmap", ""]
    dct_runs = [run for r in by_method["dct-marl"] for run in r.eval_runs]
    if dct_runs:
        from dct.analysis.heatmap import communication_frequency, heatmap_png, vehicle_labels

        traces = [t for run in dct_runs for t in load_traces(run, ADJACENCY)[0]]
        freq = communication_frequency(traces)
        heatmap_png(freq, out_dir / "heatmap.png", title="Communication heatmap: DCT-MARL")
        names = vehicle_labels(freq.shape[0])
        md += [f"Fraction of eval steps in which the receiver used the sender's information "
               f"({len(traces)} episodes; the leader is not an agent: its column is empty).", "",
               "![heatmap](heatmap.png)", ""]  # fmt: skip
        md += _md_table(["sender \\ receiver", *names],
                        [[names[s], *("—" if np.isnan(v) else f"{v:.2f}" for v in freq[s])] for s in range(len(names))])  # fmt: skip
    else:
        md += [f"DCT-MARL: {NOT_RUN}.", ""]

    md += ["## Decision time per step", ""]
    md += ["Wall time of the controller's act() measured in every eval cell (timing.json of the eval run), "
           f"next to the paper's ≈ {PAPER_DECISION_MS:g} ms per decision step (3.7 s per 600-step simulation "
           "on a 2.0 GHz quad-core i5). act() decides E platoons at once; the per-platoon figure divides by E. "
           "Cells ran in parallel, so the figures include contention for the cores.", ""]  # fmt: skip
    md += decision_time_lines(rows)

    md += ["## Robustness: packet loss × delay (abstract channel)", ""]
    grids = robustness_grids(states, runs_dir)
    if grids:
        robustness_png(grids, out_dir / "robustness.png")
        md += ["String stability S of the last CAV (mean over seeds × episodes) and, in brackets, the number of "
               "collisions over all episodes, on the abstract channel with Bernoulli loss and constant delay.", "",
               "![robustness](robustness.png)", ""]  # fmt: skip
        for method, g in grids.items():
            md += [f"**{METHOD_LABELS.get(method, method)}** ({g['cav']}: S (collisions))", ""]
            lines = []
            for i, p in enumerate(g["losses"]):
                cells = [NOT_RUN if not np.isfinite(g["s"][i, j]) else f"{g['s'][i, j]:.3g} ({int(g['c'][i, j])})"
                         for j in range(len(g["delays"]))]  # fmt: skip
                lines.append([f"{100 * p:g} %", *cells])
            md += _md_table(["loss \\ delay", *(f"{d:g} ms" for d in g["delays"])], lines)
        absent = [METHOD_LABELS[m] for m in METHODS if m not in grids]
        if absent:
            md += [f"{', '.join(absent)}: {NOT_RUN}.", ""]
    else:
        md += [f"{NOT_RUN} (no eval run on the abstract channel with Bernoulli loss and constant delay).", ""]

    md += ["## Appendix: every eval run", "", "The numbers `dct compare` prints for these runs:", ""]
    per_run = [pr for r in rows for pr in r.per_run]
    md += metric_table(per_run, ALL_METRICS) if per_run else [NOT_RUN, ""]
    data = {"rows": {r.label: r.metrics for r in rows}, "per_run": dict(per_run), "profile": profile}
    return "\n".join(md).rstrip() + "\n", data


def write_report(sweep_ids: Sequence[str], runs_dir: str | Path, out_dir: str | Path,
                 command: str | None = None) -> Path:  # fmt: skip
    """Write out_dir/README.md and its PNGs; returns the Markdown path."""
    text, _ = build_report(sweep_ids, runs_dir, out_dir, command)
    path = Path(out_dir) / "README.md"
    path.write_text(text)
    return path
