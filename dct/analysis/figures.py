"""Bare matplotlib figures (Agg, no pyplot) and saving them, by atomic replace, in the format their path's
suffix names."""

from __future__ import annotations

import io
from pathlib import Path

from dct.core.errors import DctError
from dct.registry.atomic import write_bytes_atomic

DPI = 100
FIGURE_FORMATS = ("png", "pdf", "svg")


class FigureFormatError(DctError):
    """A figure path whose suffix names no format matplotlib writes here."""

    exit_code = 2


def figure_format(path: str | Path) -> str:
    """png, pdf or svg from the path's suffix (checked before any work, so a typo fails fast)."""
    fmt = Path(path).suffix.lower().lstrip(".")
    if fmt not in FIGURE_FORMATS:
        raise FigureFormatError(
            f"{path}: the suffix picks the figure format, one of {', '.join('.' + f for f in FIGURE_FORMATS)}"
        )
    return fmt


def new_figure(width_in: float, height_in: float, layout: str | None = "constrained"):
    # A bare Figure with its own Agg canvas: no global backend switch, safe inside any process.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path: str | Path, dpi: int | None = None, **kwargs) -> Path:
    """Write `fig` to `path` in the suffix's format (dpi: raster resolution; pdf/svg stay vector). The file
    is replaced whole: never half a figure, and a symlink at `path` is replaced, not written through."""
    path = Path(path)
    fmt = figure_format(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi or DPI, **kwargs)
    write_bytes_atomic(path, buf.getvalue())
    return path
