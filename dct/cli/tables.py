"""Terminal tables shared by several commands (a run's per-CAV metrics)."""

from __future__ import annotations

from rich.text import Text

from dct.analysis.compare import compare_table
from dct.analysis.loaders import read_metrics as read_metrics  # the commands take it from here
from dct.analysis.loaders import run_label
from dct.cli.common import console
from dct.registry import Run

TABLE_METRICS = (
    "string_stability", "comfort", "rms_spacing_error_m", "min_gap_m", "rms_jerk_mps3", "collisions",
)
SAFETY_METRIC = "safety_intervention_rate"


def table_metrics(metrics: list[dict]) -> tuple[str, ...]:
    """TABLE_METRICS, plus the safety layer's intervention rate when any of the runs had the layer on."""
    shielded = any(SAFETY_METRIC in m.get("metrics", {}) for m in metrics)
    return TABLE_METRICS + ((SAFETY_METRIC,) if shielded else ())


def metrics_table(run: Run, metrics: dict):
    n = metrics.get("episodes", 0)
    return compare_table(
        [(run_label(run), metrics)], table_metrics([metrics]), title=f"{run.id}: {n} episode(s), mean ± 95 % CI",
        width=console.width,
    )


SPLIT_ORDER = ("train", "test", "custom")  # dct.data.splits' names, in the order eval prints them


def split_names(metrics: dict) -> list[str]:
    """The splits a metrics.json reports, train, test, custom, then any other (a metrics.json from before
    `splits`: its headline, as train)."""
    splits = metrics.get("splits")
    if not isinstance(splits, dict) or not splits:
        return ["train"]
    return sorted(splits, key=lambda s: (SPLIT_ORDER.index(s) if s in SPLIT_ORDER else len(SPLIT_ORDER), s))


def split_part(metrics: dict, split: str) -> dict | None:
    """A metrics.json seen through one split (its aggregates and episodes), None when it has none."""
    from dct.analysis.compare import split_view

    if not isinstance(metrics.get("splits"), dict) or not metrics["splits"]:
        return metrics if split == "train" else None
    return split_view(metrics, split)


def split_title(split: str, custom_files: list[str] | None = None, short: bool = False) -> str:
    """`train profiles`, `test split`, `custom: my.csv, other.csv` (the user's own leaders, by file name);
    `short`: train, test, custom: ... (a column of the headline table)."""
    if split == "train":
        return "train" if short else "train profiles"
    if split == "test":
        return "test" if short else "test split (leaders never trained on)"
    if split == "custom" and custom_files:
        return f"custom: {', '.join(custom_files)}"
    return split


def split_tables(run: Run, metrics: dict, label: str, yardsticks: list[tuple[str, dict]],
                 custom_files: list[str] | None = None) -> list:
    """One per-CAV table per split of an eval run, with its episode count; each yardstick's (label,
    metrics.json) rows on the same split under the run's own."""
    names = table_metrics([metrics])
    out = []
    for split in split_names(metrics):
        mine = split_part(metrics, split)
        if mine is None:
            continue
        rows = [(label, mine)] + [(y, v) for y, ym in yardsticks if ym and (v := split_part(ym, split)) is not None]
        beside = "; yardsticks on the same episodes below" if len(rows) > 1 else ""
        title = (f"{run.id} · {split_title(split, custom_files)}: {mine.get('episodes', 0)} episode(s), "
                 f"mean ± 95 % CI{beside}")  # fmt: skip
        out.append(compare_table(rows, names, title=title, width=console.width))
    return out


def eval_headline_table(metrics: dict, label: str, yardsticks: list[tuple[str, dict]], bound: dict | None,
                        custom_files: list[str] | None = None):
    """Per split: episodes, then for the run and each yardstick the all-CAV mean S_i (the headline), the
    gap to the preview bound (where `bound`, its metrics.json, is known) and the CAV2-5 mean (secondary);
    a yardstick without a run (metrics {}: nothing to run in this setting) is its label beside dashes."""
    from rich.table import Table

    from dct.analysis.bound import gap_to_bound, mean_s

    table = Table(title="headline: mean S_i over all CAVs (CAV2–5: secondary, it can hide a sacrificed CAV1)",
                  caption=None if bound is not None or not yardsticks else
                  "gap to the preview bound: once `dct yardsticks` or `dct oracle` has computed it on these episodes")
    cols = ["split", "episodes", "method", "S_i all CAVs", *(["gap to bound"] if bound is not None else []),
            "S_i CAV2–5 (secondary)"]
    widest = max(len(name) for name, _ in [(label, metrics), *yardsticks])
    for col in cols:  # the method labels stay whole (the split's title wraps instead)
        table.add_column(col, justify="left" if col in ("split", "method") else "right",
                         min_width=widest if col == "method" else None)
    fmt = lambda x: "—" if x is None else f"{x:.4f}"  # noqa: E731
    for k, split in enumerate(split_names(metrics)):
        mine = split_part(metrics, split)
        if mine is None:
            continue
        if k:
            table.add_section()
        lower = mean_s(bound, split) if bound is not None and split_part(bound, split) is not None else None
        for j, (name, m) in enumerate([(label, metrics), *yardsticks]):
            if m and split_part(m, split) is None:
                continue
            s_all = mean_s(m, split) if m else None
            gap = gap_to_bound(s_all, lower)
            cells = [split_title(split, custom_files, short=True) if j == 0 else "", str(mine.get("episodes", "—")) if j == 0 else "",
                     name, fmt(s_all), *([("—" if gap is None else f"{100 * gap:+.1f} %")] if bound is not None else []),
                     fmt(mean_s(m, split, first_cav=2) if m else None)]  # fmt: skip
            table.add_row(*[Text(c) for c in cells])
    return table
