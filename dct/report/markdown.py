"""Markdown tables: the generic table and the per-CAV metric table with `dct compare`'s numbers."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from dct.analysis.compare import (
    compare_data,
    format_cell,  # the exact cell format `dct compare` prints
)

NOT_RUN = "not run"


def md_table(header: Sequence[str], lines: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in line) + " |" for line in lines]
    return out + [""]


def metric_table(
    rows: Sequence[tuple[str, dict | None]], metrics: Sequence[str], n_cavs: int = 5,
    sizes: Mapping[str, str] | None = None,
) -> list[str]:
    """A Markdown table with the numbers of compare_data (the same cells `dct compare` prints, best
    in bold); a row without metrics reads "not run". `n_cavs`: columns when no row has metrics;
    `sizes`: label -> `seeds × episodes`, a column after the method."""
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
            size = [sizes.get(label, "")] if sizes is not None else []
            if m is None:
                lines.append([head, label, *size, *([NOT_RUN] + [""] * (len(cavs) - 1))])
                continue
            k, r = by_label[label]
            cells = []
            for i, (mean, ci) in enumerate(zip(r["mean"], r["ci95"], strict=True)):
                text = format_cell(mean, ci)
                cells.append(f"**{text}**" if k in block["best"][i] and mean is not None else text)
            lines.append([head, label, *size, *cells])
    return md_table(["Metric", "Method", *(["seeds × ep."] if sizes is not None else []), *cavs], lines)
