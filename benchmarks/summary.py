"""The figures `make bench` (run_all.py) gathers into one table: a bench run with `--summary FILE`
appends each of its headline ratios to FILE as one JSON line."""

from __future__ import annotations

import json
import os
from pathlib import Path


def load_average() -> str:
    one, five, _ = os.getloadavg()
    return f"load {one:.1f} / {five:.1f}"


def add_row(path: Path | None, what: str, ratio: float, target: str, met: bool | None, detail: str) -> None:
    """One row: what is compared, the ratio, its target ("<= 1.10", or "" for none), whether it is met
    (None: no target), and what the ratio is made of (the figures, the command's settings, the load)."""
    if path is None:
        return
    row = {"what": what, "ratio": round(ratio, 3), "target": target, "met": met,
           "detail": f"{detail}; {load_average()}"}
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(row) + "\n")
