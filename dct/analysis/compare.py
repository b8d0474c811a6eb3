"""Per-CAV comparison of runs shaped like the paper's Tables II/III: metric x run rows, mean ± 95 % CI."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from rich.table import Table
from rich.text import Text

from dct.analysis.metrics import METRICS, cav_labels, headline_episodes
from dct.analysis.names import STATS as STATS  # the CLI reads it there, without this module

DEFAULT_METRICS = ("string_stability", "comfort")


def split_view(run_metrics: dict, split: str) -> dict | None:
    """A run_metrics dict restricted to one split (metrics.json `splits`, and its episodes), None if the run
    has none of it."""
    part = (run_metrics.get("splits") or {}).get(split)
    if part is None:
        return None
    episodes = [ep for ep in run_metrics.get("per_episode", []) if ep.get("split") == split]
    return {**run_metrics, **part, "per_episode": episodes}


def headline_view(run_metrics: dict) -> dict:
    """run_metrics with only the headline's episodes (metrics.headline_episodes, as run_metrics' summary),
    so seed-level statistics pool exactly what the headline pools."""
    return {**run_metrics, "per_episode": headline_episodes(run_metrics.get("per_episode", []))}


def extra_splits(runs: Sequence[tuple[str, dict]]) -> list[str]:
    """Splits besides the headline that some run reports (today: `test`), for a table each."""
    from dct.data.splits import TEST_SPLIT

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


def metric_block(name: str, rows: list, best: list) -> dict:
    """One metric's entry of compare_data / seed_compare_data: its label, unit, direction, rows and best."""
    spec = METRICS.get(name)
    return {
        "label": spec.label if spec else name,
        "unit": spec.unit if spec else "",
        "lower_is_better": spec.lower_is_better if spec else True,
        "rows": rows,
        "best": best,
    }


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
        out["metrics"][name] = metric_block(name, rows, best)
    return out


def _compact_cell(text: str) -> str:
    """The interval under its value, one bound a line: `0.123 ± 0.010` -> 0.123 / ±0.010 and
    `0.133 [0.130, 0.134]` -> 0.133 / [0.130, / 0.134]."""
    value, _, rest = text.partition(" ")
    return value if not rest else value + "\n" + rest.replace("± ", "±").replace(", ", ",\n")


def metric_blocks_table(
    blocks: Sequence[tuple[str, Sequence[tuple[str, Sequence[str], Sequence[tuple[str, bool]]]]]],
    lead: Sequence[str],
    cavs: Sequence[str],
    title: str | None = None,
    caption: str | None = None,
    width: int | None = None,
) -> Table:
    """The layout of compare_table and seed_compare_table: one block of rows per metric, one row per run or
    method, CAV columns, bold cells.

    `blocks` holds (metric heading, rows) and each row (label, extra lead cells, [(cell text, bold)]);
    `lead` names the label column and the extra ones. Given the terminal `width` and too little of it,
    the metric becomes a heading row of its block and each interval goes under its value, so labels stay
    whole at 80 columns (never `paper-d…`).
    """
    def widest(texts) -> int:
        return max((len(t) for t in texts), default=0)

    rows = [row for _, block_rows in blocks for row in block_rows]
    full = (widest(h for h, _ in blocks) + widest(r[0] for r in rows)
            + sum(widest(r[1][j] for r in rows) for j in range(len(lead) - 1))
            + sum(widest(r[2][i][0] for r in rows) for i in range(len(cavs)))
            + 3 * (len(lead) + len(cavs) + 1) + 1)  # fmt: skip
    compact = width is not None and width < full
    table = Table(title=title, caption=caption)
    if not compact:
        table.add_column("Metric", style="cyan")
    # min_width keeps every label whole; a longer metric heading row may wrap instead
    table.add_column(lead[0], min_width=max(widest(r[0] for r in rows), len(lead[0])))
    for name in lead[1:]:
        table.add_column(name.replace(" ", "\n", 1) if compact else name, justify="right")
    for cav in cavs:
        table.add_column(cav, justify="right")
    for m_index, (head, block_rows) in enumerate(blocks):
        if m_index:
            table.add_section()
        if compact:
            table.add_row(Text(head, style="bold cyan"), *([""] * (len(lead) - 1 + len(cavs))))
        for k, (label, extra, cells) in enumerate(block_rows):
            texts = [Text(_compact_cell(t) if compact else t, style="bold" if bold else "") for t, bold in cells]
            first = [] if compact else [Text(head if k == 0 else "")]  # Text: no markup in labels or units
            extras = [Text(x.replace(" × ", "×") if compact else x) for x in extra]  # 3 × 18 -> 3×18
            table.add_row(*first, Text(label), *extras, *texts)
    return table


def _heading(block: dict) -> str:
    arrow = "↓" if block["lower_is_better"] else "↑"
    unit = f" [{block['unit']}]" if block["unit"] else ""
    return f"{block['label']}{unit} {arrow}"


def compare_table(
    runs: Sequence[tuple[str, dict]], metrics: Sequence[str] = DEFAULT_METRICS, title: str | None = None,
    width: int | None = None,
) -> Table:
    """A rich Table: one block of rows per metric, one row per run, CAV columns, best value bold
    (compact where `width` is too narrow: metric_blocks_table)."""
    data = compare_data(runs, metrics)
    blocks = [
        (_heading(block), [
            (row["run"], (), [(format_cell(mean, ci), k in block["best"][i])
                              for i, (mean, ci) in enumerate(zip(row["mean"], row["ci95"], strict=True))])
            for k, row in enumerate(block["rows"])
        ])
        for block in data["metrics"].values()
    ]  # fmt: skip
    return metric_blocks_table(blocks, ("Run",), data["cavs"], title=title, width=width)



def method_key(resolved: dict) -> str:
    """What makes two runs the same method: the resolved recipe without its root seed and without
    record.scene and record.scene_envs (logging the 3D view changes no number)."""
    import orjson

    same = {k: v for k, v in resolved.items() if k != "seed"}
    if isinstance(same.get("record"), dict):
        same["record"] = {k: v for k, v in same["record"].items() if k not in ("scene", "scene_envs")}
    return orjson.dumps(same, option=orjson.OPT_SORT_KEYS).decode()


def _dotted(data, prefix: str = "") -> dict[str, object]:
    if not isinstance(data, dict):
        return {prefix: data}
    out: dict[str, object] = {}
    for key, value in data.items():
        out.update(_dotted(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def method_entries(runs: Sequence[tuple[object, dict]]) -> list[tuple[str, dict | None, tuple[object, dict]]]:
    """group_methods' input from (registry Run, run_metrics) pairs: the method's label
    (dct.analysis.run_names.method_label), the resolved recipe (None when unreadable; an eval of a trained
    policy adds the `checkpoint` it ran, so two checkpoints are two methods) and (root seed, metrics)."""
    from dct.analysis.run_names import method_label
    from dct.core.errors import DctError
    from dct.core.recipe import parse_yaml
    from dct.registry import run_method

    out = []
    for run, rm in runs:
        path = run.dir / "resolved.yaml"
        try:
            resolved = parse_yaml(path.read_text(), source=str(path))
        except (OSError, DctError):
            resolved = None
        if isinstance(resolved, dict) and run.info.get("checkpoint") is not None:
            resolved = {**resolved, "checkpoint": run.info["checkpoint"]}
        out.append((method_label(run_method(run.dir, run.info)), resolved if isinstance(resolved, dict) else None,
                    (run.info.get("seed"), rm)))  # fmt: skip
    return out


# the fields that tell two runs of one method apart first, and how a label says them
SALIENT = ("checkpoint", "train.total_steps", "channel.model", "name")


def _salient_text(path: str, value) -> str:
    from dct.analysis.run_names import steps_text

    if path in ("checkpoint", "train.total_steps") and isinstance(value, int):
        return steps_text(value)
    if path == "channel.model":
        return str(value)
    return f"recipe {value}" if path == "name" else f"{path}={value}"


def view_methods(methods: Sequence[tuple[str, Sequence[tuple[object, dict]]]],
                 view: Callable[[dict], dict | None]) -> list[tuple[str, list[tuple[object, dict]]]]:  # fmt: skip
    """group_methods' methods with each run's metrics seen through `view` (headline_view, a split_view):
    runs whose view is None are left out, and so are methods left without a run."""
    out = []
    for label, runs in methods:
        kept = [(seed, v) for seed, rm in runs if (v := view(rm)) is not None]
        if kept:
            out.append((label, kept))
    return out


def group_methods(entries: Sequence[tuple[str, dict | None, object]]) -> list[tuple[str, list]]:
    """Group (method label, resolved recipe dict or None, payload) by method_key, in first-seen order.

    Methods sharing a label are told apart by the salient fields in which they differ (SALIENT: steps,
    channel, recipe name; e.g. `DCT-MARL (1M steps, cv2x, recipe paper-dct)`), or where none differs by up
    to three others (`PATH CACC (algo.c1=0)`). An entry without a readable recipe is a method of its own.
    """
    groups: dict[str, tuple[str, dict | None, list]] = {}
    for n, (name, resolved, payload) in enumerate(entries):
        key = method_key(resolved) if resolved is not None else f"#{n}"
        groups.setdefault(key, (name, resolved, []))[2].append(payload)
    by_name: dict[str, list[str]] = {}
    for key, (name, _, _) in groups.items():
        by_name.setdefault(name, []).append(key)
    out = []
    for key, (name, resolved, payloads) in groups.items():
        label = name
        siblings = [groups[k][1] for k in by_name[name] if k != key]
        if siblings and resolved is not None:
            mine = _dotted({k: v for k, v in resolved.items() if k != "seed"})
            others = [_dotted({k: v for k, v in s.items() if k != "seed"}) for s in siblings if s is not None]
            differ = [p for p, v in mine.items() if any(o.get(p, object()) != v for o in others)]
            salient = [p for p in SALIENT if p in differ]
            label = f"{name} ({', '.join(_salient_text(p, mine[p]) for p in salient or differ[:3])})" if differ else name
        out.append((label, payloads))
    return out


def cav_value(name: str, cav: int) -> Callable[[dict], float | None]:
    """An episode record's value of one per-CAV metric (None where the episode has none)."""

    def value(ep: dict) -> float | None:
        values = (ep.get("metrics") or {}).get(name) or []
        return values[cav] if cav < len(values) else None

    return value


def _episodes_by_profile(rm: dict, value_of: Callable[[dict], float | None]) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for ep in rm.get("per_episode", []):
        out.setdefault(str(ep.get("profile") or ""), []).append(value_of(ep))
    return out


def _merge_seeds(seed_runs: Sequence[tuple[object, dict]]) -> list[tuple[object, list[dict]]]:
    """Runs that share a seed are one seed (their episodes pooled), so seeds are never counted twice."""
    merged: dict[object, list[dict]] = {}
    for seed, rm in seed_runs:
        merged.setdefault(seed, []).append(rm)
    return list(merged.items())


def eval_tasks(rms: Sequence[dict]) -> list[str]:
    """The strata of the bootstrap: every eval profile of these run_metrics, in first-seen order."""
    return list(dict.fromkeys(str(ep.get("profile") or "") for rm in rms for ep in rm.get("per_episode", [])))


def method_scores(seed_runs: Sequence[tuple[object, dict]], value_of: Callable[[dict], float | None],
                  tasks: list[str], by_episode: bool = False):  # fmt: skip
    """The (runs, tasks) score matrix of one method and episode value (cav_value, or any scalar of an
    episode record), and the resampling unit: each seed's mean per task when there are two or more
    seeds, else (or when `by_episode`) every episode of every seed a run of its task."""
    import numpy as np

    from dct.analysis.stats import episode_matrix, score_matrix

    per_seed = []
    for _, rms in _merge_seeds(seed_runs):
        pooled: dict[str, list[float]] = {}
        for rm in rms:
            for task, values in _episodes_by_profile(rm, value_of).items():
                pooled.setdefault(task, []).extend(values)
        per_seed.append(pooled)
    if len(per_seed) >= 2 and not by_episode:
        return score_matrix(per_seed, tasks)[0], "seeds"
    if len(per_seed) <= 1:
        return episode_matrix(per_seed[0] if per_seed else {}, tasks), "episodes"
    return np.vstack([episode_matrix(p, tasks) for p in per_seed]), "episodes"


def method_size(seed_runs: Sequence[tuple[object, dict]]) -> dict:
    """{"n_seeds", "episodes_per_seed", "unit"} of a method's runs (size_label prints it)."""
    seeds = _merge_seeds(seed_runs)
    return {"n_seeds": len(seeds),
            "episodes_per_seed": [sum(len(rm.get("per_episode", [])) for rm in rms) for _, rms in seeds],
            "unit": "seeds" if len(seeds) >= 2 else "episodes"}  # fmt: skip


def estimate_dict(est) -> dict | None:
    import math

    if math.isnan(est.value):
        return None
    return {"value": est.value, "lo": est.lo, "hi": est.hi}


def clear_best(estimates: Sequence[dict | None], lower: bool) -> list[int]:
    """[k] of the estimate ({"value", "lo", "hi"}) with the best value when its interval clears every
    other's, [] otherwise or with fewer than two estimates."""
    from dct.analysis.stats import Estimate

    present = [(k, Estimate(**e)) for k, e in enumerate(estimates) if e is not None]
    if len(present) < 2:
        return []
    pick = min if lower else max
    k_best, best = pick(present, key=lambda item: item[1].value)
    return [k_best] if all(best.separated(e, lower) for k, e in present if k != k_best) else []


def seed_compare_data(
    methods: Sequence[tuple[str, Sequence[tuple[object, dict]]]],
    metrics: Sequence[str] = DEFAULT_METRICS,
    stat: str = "mean",
    reps: int | None = None,
    seed: int | None = None,
) -> dict:
    """Seed-level numbers of every method, metric and CAV: the mean and IQM with 95 % stratified bootstrap
    intervals, and which methods are best where the intervals separate.

    `methods` pairs a label with (seed, run_metrics()) of each of its runs. Returns {"cavs", "stat",
    "methods": [{"label", "n_seeds", "episodes_per_seed", "unit"}], "metrics": {name: {"label", "unit",
    "lower_is_better", "rows": [{"method", "mean": [est], "iqm": [est]}], "best": [[method indices]]}}};
    est is {"value", "lo", "hi"} or None. "best" names the method whose `stat` is best only where its
    interval lies clear of every other method's interval on that CAV (no entry otherwise).
    """
    from dct.analysis import stats as st

    if stat not in STATS:
        raise ValueError(f"stat is one of {STATS}, not {stat!r}")
    reps = st.BOOTSTRAP_REPS if reps is None else reps
    seed = st.BOOTSTRAP_SEED if seed is None else seed
    all_rms = [rm for _, runs in methods for _, rm in runs]
    n_cavs = max((len(rm.get("cavs", [])) for rm in all_rms), default=0)
    tasks = eval_tasks(all_rms)
    out: dict = {"cavs": cav_labels(n_cavs), "stat": stat,
                 "methods": [{"label": label, **method_size(runs)} for label, runs in methods], "metrics": {}}
    for name in metrics:
        spec = METRICS.get(name)
        lower = spec.lower_is_better if spec else True
        rows = []
        for label, runs in methods:
            row: dict = {"method": label, "mean": [], "iqm": []}
            for cav in range(n_cavs):
                scores, _ = method_scores(runs, cav_value(name, cav), tasks)
                row["mean"].append(estimate_dict(st.bootstrap_aggregate(scores, st.mean_rows, reps, seed)))
                row["iqm"].append(estimate_dict(st.bootstrap_aggregate(scores, st.iqm_rows, reps, seed)))
            rows.append(row)
        best = [clear_best([r[stat][cav] for r in rows], lower) for cav in range(n_cavs)]
        out["metrics"][name] = metric_block(name, rows, best)
    return out


def improvement_data(
    methods: Sequence[tuple[str, Sequence[tuple[object, dict]]]],
    metric: str = "string_stability",
    reps: int | None = None,
    seed: int | None = None,
) -> dict:
    """P(row method improves on column method) on `metric`, every (profile, CAV) pair a task, with 95 %
    intervals. Seeds are the unit where both methods have two or more, episodes otherwise."""
    import numpy as np

    from dct.analysis import stats as st

    reps = st.BOOTSTRAP_REPS if reps is None else reps
    seed = st.BOOTSTRAP_SEED if seed is None else seed
    spec = METRICS.get(metric)
    lower = spec.lower_is_better if spec else True
    all_rms = [rm for _, runs in methods for _, rm in runs]
    n_cavs = max((len(rm.get("cavs", [])) for rm in all_rms), default=0)
    tasks = eval_tasks(all_rms)

    def matrix(runs, by_episode: bool):
        """Every CAV's (runs, tasks) block side by side: each (profile, CAV) pair a task."""
        blocks = [method_scores(runs, cav_value(metric, c), tasks, by_episode)[0] for c in range(n_cavs)]
        depth = max((b.shape[0] for b in blocks), default=0)
        padded = [np.vstack([b, np.full((depth - b.shape[0], b.shape[1]), np.nan)]) for b in blocks]
        return np.hstack(padded) if padded else np.empty((0, 0))

    n_seeds = [len(_merge_seeds(runs)) for _, runs in methods]
    # each method's two matrices once (by seed, by episode), not once per pair of methods
    by_seed = [matrix(runs, False) if n >= 2 else None for (_, runs), n in zip(methods, n_seeds, strict=True)]
    by_ep = [matrix(runs, True) for _, runs in methods] if min(n_seeds, default=2) < 2 else []
    grid: list[list[dict | None]] = []
    units: list[list[str | None]] = []
    for a in range(len(methods)):
        grid.append([])
        units.append([])
        for b in range(len(methods)):
            if a == b:
                grid[-1].append(None)
                units[-1].append(None)
                continue
            by_episode = min(n_seeds[a], n_seeds[b]) < 2
            x, y = (by_ep[a], by_ep[b]) if by_episode else (by_seed[a], by_seed[b])
            grid[-1].append(estimate_dict(st.bootstrap_improvement(x, y, lower, reps, seed)))
            units[-1].append("episodes" if by_episode else "seeds")
    return {
        "metric": metric,
        "lower_is_better": lower,
        "methods": [m for m, _ in methods],
        "matrix": grid,
        "units": units,
    }


def format_interval(est: dict | None) -> str:
    """`value [lo, hi]` in the value's format (compare_table's rule), or — when undefined."""
    if est is None:
        return "—"
    spec = _spec(est["value"])
    if est["lo"] == est["hi"] == est["value"]:
        return f"{est['value']:{spec}}"
    return f"{est['value']:{spec}} [{est['lo']:{spec}}, {est['hi']:{spec}}]"


def size_label(method: dict) -> str:
    """`3 × 18` (seeds × episodes per seed); `1 × 18 ep.` when the interval is over episodes."""
    counts = sorted(set(method["episodes_per_seed"]))
    per = str(counts[0]) if len(counts) == 1 else f"{counts[0]}–{counts[-1]}"
    return f"{method['n_seeds']} × {per}" + (" ep." if method["unit"] == "episodes" else "")


def seed_compare_table(data: dict, title: str | None = None, width: int | None = None) -> Table:
    """A rich Table of seed_compare_data: one block per metric, one row per method with its seeds ×
    episodes, CAV cells `value [95 % CI]`, bold only where the intervals separate (compact where `width`
    is too narrow: metric_blocks_table)."""
    stat = data["stat"]
    blocks = [
        (_heading(block), [
            (row["method"], (size_label(data["methods"][k]),),
             [(format_interval(est), k in block["best"][i]) for i, est in enumerate(row[stat])])
            for k, row in enumerate(block["rows"])
        ])
        for block in data["metrics"].values()
    ]  # fmt: skip
    return metric_blocks_table(blocks, ("Method", "seeds × ep."), data["cavs"], title=title,
                               caption=_caption(data), width=width)


def _caption(data: dict) -> str:
    what = "mean over seeds" if data["stat"] == "mean" else "interquartile mean over seeds × profiles"
    text = f"{what} [95 % stratified bootstrap CI over seeds, profiles as strata]; bold: CIs separate"
    if any(m["unit"] == "episodes" for m in data["methods"]):
        text += "; ep.: one seed, so the CI is over its episodes (it says nothing about seed variance)"
    return text


def improvement_table(data: dict, title: str | None = None) -> Table:
    """P(row improves on column) [95 % CI]."""
    spec = METRICS.get(data["metric"])
    name = spec.label if spec else data["metric"]
    table = Table(
        title=title
        or f"P(row improves on column), {name} ({'lower' if data['lower_is_better'] else 'higher'} is better)"
    )
    # numbered columns: whole method labels once per row, not squeezed into narrow column headers
    table.add_column("Method", no_wrap=True)
    for k in range(len(data["methods"])):
        table.add_column(f"vs {k + 1}", justify="right")
    for k, (label, row, units) in enumerate(zip(data["methods"], data["matrix"], data["units"], strict=True)):
        cells = []
        for est, unit in zip(row, units, strict=True):
            text = "" if est is None and unit is None else format_interval(est)
            cells.append(Text(text + (" ep." if unit == "episodes" else "")))
        table.add_row(Text(f"{k + 1}. {label}"), *cells)
    return table
