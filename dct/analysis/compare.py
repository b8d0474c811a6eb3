"""Per-CAV comparison of runs shaped like the paper's Tables II/III: metric x run rows, mean ± 95 % CI."""

from __future__ import annotations

from collections.abc import Sequence

from rich.table import Table
from rich.text import Text

from dct.analysis.metrics import METRICS, cav_labels

DEFAULT_METRICS = ("string_stability", "comfort")


def split_view(run_metrics: dict, split: str) -> dict | None:
    """A run_metrics dict restricted to one split (metrics.json `splits`), None if the run has none of it."""
    part = (run_metrics.get("splits") or {}).get(split)
    return None if part is None else {**run_metrics, **part}


def extra_splits(runs: Sequence[tuple[str, dict]]) -> list[str]:
    """Splits besides the headline that some run reports (today: `test`), for a table each."""
    from dct.splits import TEST_SPLIT

    return [TEST_SPLIT] if any(split_view(rm, TEST_SPLIT) for _, rm in runs) else []


def _spec(x: float) -> str:
    """The format of a mean: 1 decimal from 100 up, 3 decimals down to 1e-3, scientific below."""
    if abs(x) >= 100:
        return ".1f"
    if x == 0 or abs(x) >= 1e-3:
        return ".3f"
    return ".2e"


def format_cell(mean: float | None, ci: float | None) -> str:
    if mean is None:
        return "—"
    spec = _spec(mean)  # the CI in the mean's format, so round-off noise reads 0.000
    return f"{mean:{spec}}" if ci is None else f"{mean:{spec}} ± {ci:{spec}}"


def compare_data(runs: Sequence[tuple[str, dict]], metrics: Sequence[str] = DEFAULT_METRICS) -> dict:
    """The numbers of compare_table as plain data.

    `runs` pairs a label with a run_metrics() dict. Returns {"cavs": [...], "metrics": {name: {"label",
    "unit", "lower_is_better", "rows": [{"run", "mean", "ci95", "n"}], "best": [[run indices], per CAV]}}};
    ties share the best place; a CAV with no value in any run has no best.
    """
    n_cavs = max((len(rm.get("cavs", [])) for _, rm in runs), default=0)
    out: dict = {"cavs": cav_labels(n_cavs), "runs": [label for label, _ in runs], "metrics": {}}
    for name in metrics:
        spec = METRICS.get(name)
        rows = []
        for label, rm in runs:
            cell = rm.get("metrics", {}).get(name, {})

            def pad(values: list, fill) -> list:
                return list(values) + [fill] * (n_cavs - len(values))

            rows.append(
                {
                    "run": label,
                    "mean": pad(cell.get("mean", []), None),
                    "ci95": pad(cell.get("ci95", []), None),
                    "n": pad(cell.get("n", []), 0),
                }
            )
        lower = spec.lower_is_better if spec else True
        best = []
        for i in range(n_cavs):
            values = [(r["mean"][i], k) for k, r in enumerate(rows) if r["mean"][i] is not None]
            if not values:
                best.append([])
                continue
            target = min(v for v, _ in values) if lower else max(v for v, _ in values)
            best.append([k for v, k in values if v == target])
        out["metrics"][name] = {
            "label": spec.label if spec else name,
            "unit": spec.unit if spec else "",
            "lower_is_better": lower,
            "rows": rows,
            "best": best,
        }
    return out


def compare_table(
    runs: Sequence[tuple[str, dict]], metrics: Sequence[str] = DEFAULT_METRICS, title: str | None = None
) -> Table:
    """A rich Table: one block of rows per metric, one row per run, CAV columns, best value bold."""
    data = compare_data(runs, metrics)
    table = Table(title=title)
    table.add_column("Metric", style="cyan")
    table.add_column("Run")
    for cav in data["cavs"]:
        table.add_column(cav, justify="right")
    for m_index, (_name, block) in enumerate(data["metrics"].items()):
        if m_index:
            table.add_section()
        arrow = "↓" if block["lower_is_better"] else "↑"
        unit = f" [{block['unit']}]" if block["unit"] else ""
        for k, row in enumerate(block["rows"]):
            cells = []
            for i, (mean, ci) in enumerate(zip(row["mean"], row["ci95"], strict=True)):
                cells.append(Text(format_cell(mean, ci), style="bold" if k in block["best"][i] else ""))
            head = f"{block['label']}{unit} {arrow}" if k == 0 else ""
            table.add_row(Text(head), Text(row["run"]), *cells)  # Text: no markup in labels or units
    return table
