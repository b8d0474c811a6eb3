"""The report's robustness section: the last CAV's string stability over packet loss x delay on the
abstract channel, one small grid per method."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from dct.analysis.figures import save_figure
from dct.analysis.loaders import run_recipe
from dct.analysis.metrics import pool_run_metrics
from dct.core.recipe import Recipe
from dct.registry import Run
from dct.report.figure import new_figure
from dct.report.labels import METHOD_LABELS, METHODS, label, method_order
from dct.report.markdown import NOT_RUN, md_table
from dct.report.rows import ReportInputs, find_or_none
from dct.sweep import SweepState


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


def _grid(points: dict[tuple[float, float], list[Run]], metrics_of: Callable[[Run], dict]) -> dict:
    losses = sorted({p for p, _ in points})
    delays = sorted({d for _, d in points})
    s = np.full((len(losses), len(delays)), np.nan)
    c = np.zeros_like(s)
    n = np.zeros_like(s)
    cav = "CAV?"
    for (p, d), runs in points.items():
        m = pool_run_metrics([metrics_of(run) for run in runs])
        i, j = losses.index(p), delays.index(d)
        last = m["metrics"]["string_stability"]["mean"][-1] if m["cavs"] else None
        s[i, j] = np.nan if last is None else last
        c[i, j] = sum(sum(v or 0 for v in ep["metrics"]["collisions"]) for ep in m["per_episode"])
        n[i, j] = m["episodes"]
        cav = m["cavs"][-1] if m["cavs"] else cav
    seeds = max(len({run.info.get("seed") for run in runs}) for runs in points.values())
    return {"losses": losses, "delays": delays, "s": s, "c": c, "n": n, "cav": cav, "seeds": seeds}


def robustness_grids(states: Sequence[SweepState], runs_dir: Path,
                     metrics_of: Callable[[Run], dict]) -> dict[str, dict]:  # fmt: skip
    """(method, variant) -> {losses, delays, s (L, D) S of the last CAV, c (L, D) collisions, n episodes,
    cav} from every finished cell of the given sweeps whose eval channel is a grid point, a method's
    algo_files variants (`tuned`, `default`; None for plain) apart, as in every table; `metrics_of` gives
    a run's run_metrics (ReportInputs.run_metrics: each log read once, its damage noted)."""
    cells: dict[tuple[str, str | None], dict[tuple[float, float], list[Run]]] = {}
    for state in states:
        for cell in state.cells:
            run = find_or_none(runs_dir, cell["run"]) if cell["status"] == "done" else None
            recipe = run_recipe(run) if run is not None else None
            point = grid_point(recipe) if recipe is not None else None
            if point is not None:
                key = (recipe.algo.name, state.spec.algo_variant(cell["values"].get("algo")))
                cells.setdefault(key, {}).setdefault(point, []).append(run)
    order = sorted(cells, key=lambda k: (method_order(k[0]), k[1] or ""))
    return {key: _grid(cells[key], metrics_of) for key in order}


def grid_label(key: tuple[str, str | None]) -> str:
    method, variant = key
    return label(method) + (f" {variant}" if variant else "")


def robustness_png(grids: dict[tuple[str, str | None], dict], path: Path) -> Path:
    """Small multiples, one per method: CAV_N's S_i over loss x delay (log colour), collisions in brackets."""
    from matplotlib.colors import LogNorm

    methods = list(grids)
    cols = min(4, len(methods))
    rows = math.ceil(len(methods) / cols)
    fig = new_figure(3.0 * cols, 2.6 * rows)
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
        ax.set_title(grid_label(method), fontsize=9)
        for i in range(len(g["losses"])):
            for j in range(len(g["delays"])):
                if np.isfinite(g["s"][i, j]):
                    ax.text(j, i, f"{g['s'][i, j]:.2g}\n({int(g['c'][i, j])})", ha="center", va="center",
                            fontsize=6, color="black")  # fmt: skip
    if image is not None:
        fig.colorbar(image, ax=fig.axes, label=f"S of {grids[methods[0]]['cav']} (log)", shrink=0.8)
    return save_figure(fig, path)


def _grid_table(key: tuple[str, str | None], g: dict) -> list[str]:
    lines = []
    for i, p in enumerate(g["losses"]):
        cells = [NOT_RUN if not np.isfinite(g["s"][i, j]) else f"{g['s'][i, j]:.3g} ({int(g['c'][i, j])})"
                 for j in range(len(g["delays"]))]  # fmt: skip
        lines.append([f"{100 * p:g} %", *cells])
    per_point = sorted({int(v) for v in g["n"].ravel() if v > 0})
    episodes = "–".join(str(v) for v in (per_point[0], per_point[-1])) if len(per_point) > 1 else str(per_point[0])
    head = [f"**{grid_label(key)}** ({g['cav']}: S (collisions); {g['seeds']} seed(s), {episodes} episodes per point)", ""]
    return head + md_table(["loss \\ delay", *(f"{d:g} ms" for d in g["delays"])], lines)


def robustness_section(inputs: ReportInputs) -> list[str]:
    out = ["## Robustness: packet loss × delay (abstract channel)", ""]
    grids = robustness_grids(inputs.states, inputs.runs_dir, inputs.run_metrics)
    if not grids:
        return out + [f"{NOT_RUN} (no eval run on the abstract channel with Bernoulli loss and constant delay).", ""]
    robustness_png(grids, inputs.out_dir / "robustness.png")
    out += ["String stability S of the last CAV (mean over seeds × episodes) and, in brackets, the number of "
            "collisions over all episodes, on the abstract channel with Bernoulli loss and constant delay.", "",
            "![robustness](robustness.png)", ""]  # fmt: skip
    for key, g in grids.items():
        out += _grid_table(key, g)
    absent = [METHOD_LABELS[m] for m in METHODS if m not in {method for method, _ in grids}]
    if absent:
        out += [f"{', '.join(absent)}: {NOT_RUN}.", ""]
    return out
