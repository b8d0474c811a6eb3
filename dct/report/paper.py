"""The paper's side of the report: which methods its Tables II and III compare, and their numbers."""

from __future__ import annotations

from collections.abc import Sequence

from dct.report.labels import METHOD_LABELS
from dct.report.markdown import md_table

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


def paper_table(methods: Sequence[str]) -> list[str]:
    lines = []
    for name, values in (("String stability S_i ↓", PAPER_S), ("Driving comfort G_i ↑", PAPER_G)):
        first = True
        for m in methods:
            if m in values:
                lines.append([name if first else "", METHOD_LABELS[m], *(f"{v:.3f}" for v in values[m])])
                first = False
    return md_table(["Metric", "Method (paper)", *(f"CAV{i}" for i in range(1, 6))], lines)
