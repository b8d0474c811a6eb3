"""The paper's side of the report: which methods its Tables II and III compare, and their numbers."""

from __future__ import annotations

from collections.abc import Sequence

from dct.methods import PAPER_G, PAPER_S, table_methods
from dct.report.labels import METHOD_LABELS
from dct.report.markdown import md_table

# The paper's Table II compares DCT-MARL with DWOC and D3PG (the classical anchors join it here);
# Table III compares it with the MARL baselines. Which method sits in which: the registry's flags.
TABLE_II = table_methods("II")
TABLE_III = table_methods("III")
PAPER_DECISION_MS = 6.0  # 3.7 s per 600-step simulation on a 2.0 GHz quad-core i5 (paper sec. VI-B)


def paper_table(methods: Sequence[str]) -> list[str]:
    """The paper's numbers of those of `methods` it reports, in the paper's row order."""
    lines = []
    for name, values in (("String stability S_i ↓", PAPER_S), ("Driving comfort G_i ↑", PAPER_G)):
        first = True
        for m in values:
            if m in methods:
                lines.append([name if first else "", METHOD_LABELS[m], *(f"{v:.3f}" for v in values[m])])
                first = False
    return md_table(["Metric", "Method (paper)", *(f"CAV{i}" for i in range(1, 6))], lines)
