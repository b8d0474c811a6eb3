"""Every figure kind dct draws is legible: no text leaves the figure, and no two methods in one figure
look alike; a method keeps its look across figures."""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex
from matplotlib.text import Text

import dct.analysis.figures
import dct.analysis.heatmap
import dct.analysis.plots
import dct.report.curves
import dct.report.robustness
from dct.analysis.episodes import EpisodeTrace
from dct.analysis.palette import COLOURS, N_LOOKS, looks, method_look, method_of
from dct.methods import METHOD_LABELS, METHOD_NAMES

# every registered method, plugin names, and a second run of one method: more series than COLOURS
_PLUGINS = [f"my-plugin-controller-{k}" for k in range(max(1, 14 - len(METHOD_NAMES)))]
SERIES = [*METHOD_LABELS.values(), *_PLUGINS, f"{METHOD_LABELS[METHOD_NAMES[0]]} (2nd run)"]


@pytest.fixture
def figures(monkeypatch) -> list:
    """The figures saved while the test runs (each module binds save_figure by name)."""
    saved = []
    real = dct.analysis.figures.save_figure

    def keep(fig, path, *args, **kwargs):
        saved.append(fig)
        return real(fig, path, *args, **kwargs)

    for module in (dct.analysis.figures, dct.analysis.plots, dct.analysis.heatmap, dct.report.curves,
                   dct.report.robustness):
        monkeypatch.setattr(module, "save_figure", keep)
    return saved


def _trace(n_steps: int = 80, n_vehicles: int = 6, seed: int = 0) -> EpisodeTrace:
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * 0.1
    speed = 20 + np.cumsum(rng.normal(0, 0.1, (n_steps, n_vehicles)), axis=0)
    nan_leader = np.where(np.arange(n_vehicles) == 0, np.nan, 1.0) * np.ones((n_steps, 1))
    n = n_vehicles
    return EpisodeTrace(
        env=0, episode=3, profile="i80_0400_veh2139_a_long_profile_name", seed=seed, step=np.arange(n_steps),
        t_s=t, position_m=np.cumsum(speed, axis=0) * 0.1, speed_mps=speed, accel_mps2=np.gradient(speed, axis=0),
        command_mps2=np.gradient(speed, axis=0), gap_m=10 * nan_leader, spacing_error_m=0.1 * nan_leader,
        speed_error_mps=0.1 * nan_leader, reward=-nan_leader, collided=np.zeros(n_steps, bool),
        delay_ms=np.full((n_steps, n, n), 50.0), dropped=np.zeros((n_steps, n, n), bool),
        adjacency=np.ones((n_steps, n, n), np.int8), adjacency_logged=np.ones(n_steps, bool),
    )


def _run_metrics(k: int, n_cavs: int = 5) -> dict:
    cell = {"mean": list(0.5 + 0.01 * k + 0.1 * np.arange(n_cavs)), "ci95": [0.02] * n_cavs}
    comfort = {"mean": [0.97 + 0.001 * k] * n_cavs, "ci95": [0.001] * n_cavs}  # a zoomed axis
    return {"cavs": [f"CAV{i + 1}" for i in range(n_cavs)], "metrics": {"string_stability": cell, "comfort": comfort}}


def _summaries(k: int) -> list[dict]:
    return [{"env_steps": 100 * s, "returns": [-500.0 + 10 * s + k, -480.0 + k]} for s in range(40)]


def _draw_everything(out: Path) -> dict[str, bool]:
    """Every figure kind, with as many methods as the registry has and the longest labels dct makes;
    -> figure name: whether its series are methods."""
    from dct.analysis.checkpoint_curve import curve_png
    from dct.analysis.plots import channel_png, metric_bars_png, reward_curve_png, traces_png

    runs = [(label, _run_metrics(k)) for k, label in enumerate(SERIES)]
    metric_bars_png(runs, out / "metrics.png")
    traces_png([(label, _trace(seed=k)) for k, label in enumerate(SERIES[:4])], out / "traces.png")
    reward_curve_png([(label, _summaries(k)) for k, label in enumerate(SERIES)], out / "reward.png")
    dct.analysis.heatmap.heatmap_png(np.random.default_rng(0).random((6, 6)), out / "heatmap.png",
                                     title="Communication heatmap: demo-dct-marl-long-recipe·3f2a1c")
    report = types.SimpleNamespace(
        probe_distance_m=np.linspace(25, 500, 12), probe_pdr=np.linspace(1, 0.8, 12),
        pdr_edges_m=np.linspace(0, 500, 11), pdr_packets=np.ones(10), pdr=np.linspace(1, 0.8, 10),
        delay_edges_ms=np.linspace(0, 100, 11), delay_counts=np.arange(10), hop_loss=np.full(5, 0.15),
    )
    channel_png(report, out / "channel.png", title="V2V channel: recipes/paper/dwoc.yaml, 16 platoons")
    sets = {"mean_s_i_from_cav2": 1.5, "max_rms_jerk_mps3": 0.4, "collisions": 0}
    rows = [{"env_steps": 50_000 * (i + 1), "wall_s": 600.0 * (i + 1),
             "sets": {"train": sets, "test": sets, "stress": {**sets, "collisions": 1}}} for i in range(6)]
    curve_png(rows, out / "checkpoints.png", "Checkpoint curve: 20261223-232408-paper-dct-marl-s0-e28979")
    band = (np.arange(20.0), -np.arange(20.0), -np.arange(20.0) - 5, -np.arange(20.0) + 5)
    dct.report.curves.reward_curves_png([(label, band) for label in SERIES], out / "reward_curves.png")
    grid = {"s": np.random.default_rng(1).random((3, 4)) + 0.1, "c": np.zeros((3, 4)),
            "delays": [0, 100, 200, 300], "losses": [0.0, 0.1, 0.3], "cav": "CAV5"}
    dct.report.robustness.robustness_png({(m, None): grid for m in METHOD_NAMES}, out / "robustness.png")
    return {"metrics": True, "traces": False, "reward": True, "heatmap": False, "channel": False,
            "checkpoints": False, "reward_curves": True, "robustness": False}


def _drawn(text: Text, fig) -> bool:
    """False for a tick label matplotlib keeps but does not draw: its tick lies outside the view."""
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if text is tick.label1 or text is tick.label2:
                    span = max(hi - lo, 1e-12)
                    return lo - 1e-9 * span <= tick.get_loc() <= hi + 1e-9 * span
    return True


def _series_looks(fig) -> list[tuple[str, str, str]]:
    """(label, colour, line style or hatch) of every labelled line and bar group of the figure."""
    out = []
    for ax in fig.axes:
        for line in ax.get_lines():
            if not line.get_label().startswith("_"):
                out.append((line.get_label(), to_hex(line.get_color()), str(line.get_linestyle())))
        for container in ax.containers:
            if container.get_label() and not container.get_label().startswith("_") and hasattr(container, "patches"):
                patch = container.patches[0]
                out.append((container.get_label(), to_hex(patch.get_facecolor()), patch.get_hatch() or ""))
    return out


def test_every_figure_keeps_its_text_inside_and_its_methods_apart(figures, tmp_path: Path) -> None:
    kinds = _draw_everything(tmp_path)
    assert len(figures) == len(kinds)
    for fig, (name, of_methods) in zip(figures, kinds.items(), strict=True):
        renderer = fig.canvas.get_renderer()
        fig.canvas.draw()
        box = fig.bbox
        texts = [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip() and _drawn(t, fig)]
        assert texts, name
        for t in texts:
            extent = t.get_window_extent(renderer)
            assert (extent.x0 >= box.x0 - 1 and extent.y0 >= box.y0 - 1 and extent.x1 <= box.x1 + 1
                    and extent.y1 <= box.y1 + 1), f"{name}: {t.get_text()!r} leaves the figure ({extent} vs {box})"
        if of_methods:
            series = _series_looks(fig)
            labels = {label for label, *_ in series}
            assert labels == set(SERIES), name
            by_label = {label: (colour, style) for label, colour, style in series}
            assert len(set(by_label.values())) == len(by_label), f"{name}: two methods drawn alike"


def test_a_method_keeps_its_look_across_figures_and_the_palette_has_twelve_colours() -> None:
    assert len(set(COLOURS)) >= 12
    rgb = np.array([[int(c[i:i + 2], 16) for i in (1, 3, 5)] for c in COLOURS], float)
    distance = np.sqrt(((rgb[:, None] - rgb[None]) ** 2).sum(-1))
    assert distance[np.triu_indices(len(COLOURS), 1)].min() > 40  # no two colours nearly alike
    # the registry's order decides: the first method's look, alone or among others, in any order
    first = METHOD_NAMES[0]
    assert method_look(first) == method_look(METHOD_LABELS[first]) == looks(["ACC", METHOD_LABELS[first]])[1]
    registered = list(METHOD_LABELS.values())
    assert looks(registered[::-1])[::-1] == looks(registered) == [method_look(m) for m in METHOD_NAMES]
    # a run label names its method by a word of it; the longest wins (ploeg-cacc, not acc)
    assert method_of("demo-ploeg-cacc·3f2a1c") == "ploeg-cacc" and method_of("paper-acc·000001") == "acc"
    assert method_of("nothing-registered") is None
    # a plugin's look is stable, and any number of registry entries get distinct looks
    assert method_look("my-plugin-controller") == method_look("My-Plugin-Controller ")
    many = [f"plugin-{k}" for k in range(N_LOOKS)]
    assert len(set(looks(many))) == N_LOOKS
