"""Sender x receiver communication frequency from /comm/adjacency: array, terminal table and figure."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from rich.style import Style
from rich.table import Table
from rich.text import Text

from dct.analysis.episodes import EpisodeTrace
from dct.analysis.figures import new_figure, save_figure

# Light to dark blue: a darker cell means r used s more often, as in the paper's heatmap.
_LIGHT = np.array([247, 251, 255])
_DARK = np.array([8, 48, 107])


def vehicle_labels(n_vehicles: int) -> list[str]:
    return ["Leader"] + [f"CAV{i}" for i in range(1, n_vehicles)]


def communication_frequency(traces: Sequence[EpisodeTrace]) -> np.ndarray:
    """freq[s][r]: fraction of logged steps in which receiver r used sender s's information.

    Only steps with an /comm/adjacency message count. The leader's receiver column (r = 0) is NaN:
    the leader is not an agent, so what it would use is not observable.
    """
    if not traces:
        return np.zeros((0, 0))
    n = traces[0].n_vehicles
    used = np.zeros((n, n), dtype=np.int64)
    steps = 0
    for tr in traces:
        logged = tr.adjacency_logged
        used += tr.adjacency[logged].sum(axis=0, dtype=np.int64)
        steps += int(logged.sum())
    freq = used / steps if steps else np.full((n, n), np.nan)
    freq[:, 0] = np.nan
    return freq


def label_colour(rgb: Sequence[float]) -> str:
    """White or black text, whichever reads better on a cell of colour rgb (0..1): by relative luminance."""
    r, g, b = (float(c) for c in rgb[:3])
    return "white" if 0.2126 * r + 0.7152 * g + 0.0722 * b < 0.45 else "black"


def _shade(value: float) -> Style:
    rgb = np.round(_LIGHT + (_DARK - _LIGHT) * float(np.clip(value, 0.0, 1.0))).astype(int)
    return Style(color=label_colour(rgb / 255.0), bold=True, bgcolor=f"rgb({rgb[0]},{rgb[1]},{rgb[2]})")


def render_terminal(
    freq: np.ndarray, title: str | None = "Communication frequency (sender x receiver)"
) -> Table:
    """A rich Table: rows = sender, columns = receiver, shaded cells; the leader column is grey."""
    labels = vehicle_labels(freq.shape[0])
    table = Table(title=title, show_lines=False)
    table.add_column("sender \\ receiver", style="bold")
    for label in labels:
        table.add_column(label, justify="center")
    for s, label in enumerate(labels):
        cells = []
        for r in range(freq.shape[1]):
            v = freq[s, r]
            if np.isnan(v):
                cells.append(Text("  —  ", style=Style(color="grey50", bgcolor="grey82")))
            else:
                cells.append(Text(f" {v:.2f} ", style=_shade(v)))
        table.add_row(label, *cells)
    return table


def heatmap_png(
    freq: np.ndarray, path: str | Path, title: str = "Communication heatmap", dpi: int | None = None
) -> Path:
    """Write the heatmap (format from the suffix): sender on the vertical axis, receiver on the horizontal."""
    from matplotlib import colormaps

    n = freq.shape[0]
    labels = vehicle_labels(n)
    cmap = colormaps["Blues"].with_extremes(bad="lightgrey")  # NaN: the leader's receiver column

    fig = new_figure(1.6 + 0.75 * n, 0.8 + 0.7 * n, layout=None)
    ax = fig.add_subplot()
    image = ax.imshow(np.ma.masked_invalid(freq), cmap=cmap, vmin=0.0, vmax=1.0)
    ax.set_xticks(range(n), labels)
    ax.set_yticks(range(n), labels)
    ax.set_xlabel("Receiver")
    ax.set_ylabel("Sender")
    ax.set_title(title)
    for s in range(n):
        for r in range(n):
            v = freq[s, r]
            if not np.isnan(v):
                ax.text(r, s, f"{v:.2f}", ha="center", va="center", fontsize=8,
                        color=label_colour(cmap(float(v))))  # fmt: skip
    fig.colorbar(image, ax=ax, label="frequency", fraction=0.046, pad=0.04)
    return save_figure(fig, path, dpi, bbox_inches="tight", pad_inches=0.1)
