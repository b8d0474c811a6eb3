"""Writing a figure as a PNG file by atomic replace (never through an existing symlink, never half a file)."""

from __future__ import annotations

import io
from pathlib import Path

from dct.registry.atomic import write_bytes_atomic


def save_png(fig, path: str | Path, **savefig_kw) -> Path:
    """Render `fig` and replace `path` with it (a symlink at `path` is replaced, not followed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", **savefig_kw)
    write_bytes_atomic(path, buf.getvalue())
    return path
