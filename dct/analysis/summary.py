"""One line per method and split: scalar episode metrics (the headline mean S_i over all CAVs, the secondary
mean over CAV2–5, worst RMS jerk, min gap and TTC, collisions, safety cut share) with seed-level statistics,
the gap to the preview bound where the bound's row is there, and where methods win, tie and lose."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from dct.analysis.compare import (
    clear_best,
    estimate_dict,
    eval_tasks,
    format_interval,
    method_scores,
    method_size,
    split_view,
    view_methods,
)
from dct.analysis.metrics import headline_episodes
from dct.data.splits import TEST_SPLIT


def _finite(values) -> list[float]:
    return [float(v) for v in values or [] if v is not None and math.isfinite(v)]


def _reduce(name: str, fn: Callable[[list[float]], float], first_cav: int = 0) -> Callable[[dict], float | None]:
    """An episode record's per-CAV values of `name` (from CAV first_cav + 1 on) reduced to one number."""

    def value(ep: dict) -> float | None:
        values = _finite(((ep.get("metrics") or {}).get(name) or [])[first_cav:])
        return fn(values) if values else None

    return value


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


@dataclass(frozen=True)
class Scalar:
    """A scalar of an episode record: its column heading, unit, direction and how to compute it."""

    name: str
    label: str
    unit: str
    lower_is_better: bool
    value: Callable[[dict], float | None]


SCALARS: dict[str, Scalar] = {
    s.name: s
    for s in (
        Scalar("s_all", "S_i all CAVs", "", True, _reduce("string_stability", _mean)),
        Scalar("s_mean", "S_i CAV2–5 (secondary)", "", True, _reduce("string_stability", _mean, first_cav=1)),
        Scalar("jerk_max", "worst RMS jerk", "m/s³", True, _reduce("rms_jerk_mps3", max)),
        Scalar("min_gap", "min gap", "m", False, _reduce("min_gap_m", min)),
        Scalar("min_ttc", "min TTC", "s", False, _reduce("min_ttc_s", min)),
        Scalar("collisions", "collisions / ep.", "", True, _reduce("collisions", sum)),
        Scalar("cut_pct", "safety cut %", "", True,
               _reduce("safety_intervention_rate", lambda v: 100.0 * _mean(v))),
    )
}  # fmt: skip
SCALAR_NOTES = ("S_i all CAVs: each episode's mean S_i over every CAV, the headline; S_i CAV2–5: the mean over "
                "CAV2 onwards, secondary (it can be lowered by sacrificing CAV1); gap to bound: (S - S_bound) / "
                "S_bound of the mean S_i all CAVs against the preview bound's row of the same split; worst RMS "
                "jerk: the episode's largest per-CAV RMS jerk; min gap / min TTC: the episode's smallest over the "
                "CAVs (an episode where no CAV closes in has no TTC); collisions / ep.: collision onsets of all "
                "CAVs per episode; safety cut %: share of steps the safety layer lowered a CAV's command, mean "
                "over CAVs.")  # fmt: skip

HEADLINE = "s_all"  # the scalar the verdicts lead with and the gap to the bound is taken on
SECOND_STAT = (HEADLINE,)  # scalars shown with both aggregates (mean and IQM over seeds x profiles)
GAP = "gap"  # the derived column: not a per-episode scalar, so never a verdict
TRAIN, TEST, STRESS = "train", TEST_SPLIT, "stress"
SPLIT_LABELS = {TRAIN: "training profiles", TEST: "test split", STRESS: "stress suite"}


def train_view(rm: dict) -> dict | None:
    """The paper's evaluation episodes (outside the test split), None when a run has none."""
    kept = headline_episodes(rm.get("per_episode", []), fallback=False)
    return {**rm, "per_episode": kept} if kept else None


SPLIT_VIEWS: dict[str, Callable[[dict], dict | None]] = {TRAIN: train_view, TEST: lambda rm: split_view(rm, TEST)}


def _collisions(runs: Sequence[tuple[object, dict]]) -> tuple[int, int]:
    """(collision onsets, collided episodes) over every episode of the runs."""
    total, collided = 0, 0
    for _, rm in runs:
        for ep in rm.get("per_episode", []):
            n = int(sum(_finite((ep.get("metrics") or {}).get("collisions"))))
            total += n
            collided += n > 0
    return total, collided


def split_methods(methods: Sequence[tuple[str, Sequence[tuple[object, dict]]]],
                  views: dict[str, Callable[[dict], dict | None]] | None = None) -> dict[str, list]:  # fmt: skip
    """summary_data's input: split name -> the methods seen through that split's view (default: the
    training profiles and the test split)."""
    return {name: view_methods(methods, view) for name, view in (views or SPLIT_VIEWS).items()}


def summary_data(
    per_split: dict[str, Sequence[tuple[str, Sequence[tuple[object, dict]]]]],
    scalars: Sequence[str] = tuple(SCALARS),
    stat: str = "mean",
    reps: int | None = None,
    seed: int | None = None,
    bound: str | None = None,
) -> dict:
    """Seed-level numbers of every method on every split: per seed the mean over episodes (per eval
    profile), then across seeds the mean and IQM with 95 % stratified bootstrap intervals.

    `per_split` maps a split name to methods, each a label with (seed, run_metrics()) of its runs on that
    split (split_methods). Returns {"splits", "stat", "scalars": [{"name", "label", "unit",
    "lower_is_better"}], "rows": [{"method", "split", "size", "collisions", "collided_episodes", "mean":
    {scalar: est}, "iqm": {scalar: est}}], "best": {split: {scalar: [row indices]}}}: rows come method by
    method (first-seen order), a method's splits side by side, none where a split has no run of it.
    "best" names a row only where its interval clears every other row's of the split. A scalar no row
    has (e.g. safety cut % without the safety layer) is left out. `bound`: the label of the preview
    bound's row; where it has a split, every row of that split gets "gap_to_bound" (on the headline's
    `stat`) and a "gap to bound" column follows the headline.
    """
    from dct.analysis import stats as st

    reps = st.BOOTSTRAP_REPS if reps is None else reps
    seed = st.BOOTSTRAP_SEED if seed is None else seed
    by_split = {split: dict(methods) for split, methods in per_split.items()}
    labels = list(dict.fromkeys(label for methods in per_split.values() for label, _ in methods))
    rows = []
    for label in labels:
        for split, by_label in by_split.items():
            runs = by_label.get(label)
            if not runs:
                continue
            tasks = eval_tasks([rm for _, rm in runs])
            total, collided = _collisions(runs)
            row = {"method": label, "split": split, "size": method_size(runs), "collisions": total,
                   "collided_episodes": collided, "mean": {}, "iqm": {}}  # fmt: skip
            for name in scalars:
                scores, _ = method_scores(runs, SCALARS[name].value, tasks)
                row["mean"][name] = estimate_dict(st.bootstrap_aggregate(scores, st.mean_rows, reps, seed))
                row["iqm"][name] = estimate_dict(st.bootstrap_aggregate(scores, st.iqm_rows, reps, seed))
            rows.append(row)
    splits = list(per_split)
    present = [n for n in scalars if any(r[stat][n] is not None for r in rows)]
    other = "iqm" if stat == "mean" else "mean"
    meta = []
    for n in present:
        spec = SCALARS[n]
        meta.append({"key": n, "name": n, "stat": stat, "label": spec.label, "unit": spec.unit,
                     "lower_is_better": spec.lower_is_better})  # fmt: skip
        if n in SECOND_STAT:  # S_i also as the other aggregate, so a seed far off the rest shows
            meta.append({**meta[-1], "key": f"{n}.{other}", "stat": other, "label": f"{spec.label} {other.upper()}"
                         if other == "iqm" else f"{spec.label} mean"})  # fmt: skip
    best: dict[str, dict[str, list[int]]] = {}
    for split in splits:
        ks = [k for k, r in enumerate(rows) if r["split"] == split]
        best[split] = {m["key"]: [ks[j] for j in clear_best([rows[k][m["stat"]][m["name"]] for k in ks],
                                                            m["lower_is_better"])] for m in meta}  # fmt: skip
    if bound is not None and HEADLINE in present and _fill_gaps(rows, bound, stat):
        at = max(i for i, m in enumerate(meta) if m["name"] == HEADLINE) + 1  # after the headline and its IQM
        meta.insert(at, {"key": GAP, "name": GAP, "stat": stat, "label": "gap to bound", "unit": "",
                         "lower_is_better": True, "derived": True})  # fmt: skip
        for split in splits:
            best[split][GAP] = []  # the headline's bold says it
    return {"splits": list(splits), "stat": stat, "scalars": meta, "rows": rows, "best": best, "bound": bound}


def _fill_gaps(rows: list[dict], bound: str, stat: str) -> bool:
    """Each row's gap_to_bound against the bound's row of its split; whether any was filled."""
    from dct.analysis.bound import gap_to_bound

    ref = {r["split"]: (r[stat].get(HEADLINE) or {}).get("value") for r in rows if r["method"] == bound}
    filled = False
    for r in rows:
        est = r[stat].get(HEADLINE)
        r["gap_to_bound"] = gap_to_bound(est["value"] if est else None, ref.get(r["split"]))
        filled |= r["gap_to_bound"] is not None
    return filled


def scalar_heading(meta: dict) -> str:
    """`worst RMS jerk [m/s³] ↓`."""
    unit = f" [{meta['unit']}]" if meta["unit"] else ""
    return f"{meta['label']}{unit} {'↓' if meta['lower_is_better'] else '↑'}"


def summary_cells(data: dict, k: int) -> list[tuple[str, bool]]:
    """Row k's cells of summary_data, one per scalar: `value [95 % CI]` and whether it is bold; the
    collision cell adds the totals, `0.000 [0.000, 0.000] (0 total; 0 ep. with any)`."""
    row = data["rows"][k]
    cells = []
    for meta in data["scalars"]:
        name = meta["name"]
        if meta.get("derived"):
            gap = row.get("gap_to_bound")
            cells.append(("—" if gap is None else f"{100 * gap:+.1f} %", False))
            continue
        text = format_interval(row[meta["stat"]][name])
        if name == "collisions":
            text += f" ({row['collisions']} total; {row['collided_episodes']} ep. with any)"
        cells.append((text, k in data["best"][row["split"]].get(meta["key"], [])))
    return cells


def summary_caption(data: dict) -> str:
    what = "mean over seeds" if data["stat"] == "mean" else "interquartile mean over seeds × profiles"
    return (f"{what} (IQM: interquartile mean over seeds × profiles) of each seed's mean over episodes [95 % stratified bootstrap CI, seeds resampled within "
            "each eval profile]; bold: the best of its split where its CI clears every other method's; "
            "ep. after seeds × episodes: one seed, so the CI is over its episodes. " + SCALAR_NOTES)  # fmt: skip


@dataclass(frozen=True)
class Verdict:
    """One comparison of the subject with its strongest opponent on one scalar and split."""

    split: str
    scalar: str
    outcome: str  # "wins", "ties" or "loses"
    opponent: str
    mine: dict
    theirs: dict


def verdicts(data: dict, subject: str, opponents: Sequence[str]) -> list[Verdict]:
    """Per split and scalar: the subject against the opponent with the best value there, `wins` /
    `loses` where the 95 % intervals separate, `ties` where they overlap; a split or scalar where the
    subject or every opponent has no value is left out."""
    from dct.analysis.stats import Estimate

    out = []
    for split in data["splits"]:
        rows = {r["method"]: r for r in data["rows"] if r["split"] == split}
        mine_row = rows.get(subject)
        rivals = [rows[o] for o in opponents if o in rows]
        if mine_row is None or not rivals:
            continue
        for meta in (m for m in data["scalars"] if m["stat"] == data["stat"] and not m.get("derived")):
            name, lower = meta["name"], meta["lower_is_better"]
            mine = mine_row[data["stat"]][name]
            theirs = [(r["method"], r[data["stat"]][name]) for r in rivals if r[data["stat"]][name] is not None]
            if mine is None or not theirs:
                continue
            pick = min if lower else max
            opponent, best = pick(theirs, key=lambda item: item[1]["value"])
            a, b = Estimate(**mine), Estimate(**best)
            outcome = "wins" if a.separated(b, lower) else "loses" if b.separated(a, lower) else "ties"
            out.append(Verdict(split, name, outcome, opponent, mine, best))
    return out


def verdict_lines(data: dict, subject: str, opponents: Sequence[str], opponent_kind: str) -> list[str]:
    """Sentences from verdicts: the tally and S_i first, then one bullet per outcome, wins before ties
    before losses. `opponent_kind` names the opponents in the text (e.g. "tuned classical controller")."""
    found = verdicts(data, subject, opponents)
    if not found:
        return [f"{subject} or every {opponent_kind} has no finished evaluation: no verdict."]
    labels = {m["name"]: m["label"] for m in data["scalars"] if m["stat"] == data["stat"]}
    count = {o: sum(v.outcome == o for v in found) for o in ("wins", "ties", "loses")}
    lines = [_headline(found, subject, opponent_kind)] if any(v.scalar == HEADLINE for v in found) else []
    lines += [f"Against the best {opponent_kind} on each metric and split (by 95 % CI separation), {subject} "
             f"wins {count['wins']}, ties {count['ties']} and loses {count['loses']} of {len(found)} comparisons."]  # fmt: skip
    for v in found:
        if v.scalar == HEADLINE:
            lines.append(f"On {labels[HEADLINE]} on the {SPLIT_LABELS.get(v.split, v.split)}, {subject} "
                         f"{_outcome_phrase(v)} {v.opponent}: {format_interval(v.mine)} vs {format_interval(v.theirs)}.")  # fmt: skip
    lines.append("")
    for outcome in ("wins", "ties", "loses"):
        for v in (v for v in found if v.outcome == outcome):
            lines.append(f"- **{outcome}** · {SPLIT_LABELS.get(v.split, v.split)} · {labels[v.scalar]}: "
                         f"{subject} {format_interval(v.mine)} vs {v.opponent} {format_interval(v.theirs)}")  # fmt: skip
    return lines


def _headline(found: Sequence[Verdict], subject: str, opponent_kind: str) -> str:
    """The bold first sentence: whether the subject beats the opponents on S_i, split by split."""
    on_s = [v for v in found if v.scalar == HEADLINE]
    short = [SPLIT_LABELS.get(v.split, v.split) for v in on_s if v.outcome != "wins"]
    if not short:
        return f"**{subject} beats the best {opponent_kind} on string stability on every split.**"
    return (f"**{subject} does not beat the best {opponent_kind} on string stability on the "
            f"{' and the '.join(short)}.**")  # fmt: skip


def _outcome_phrase(v: Verdict) -> str:
    return {"wins": "beats", "ties": "does not separate from", "loses": "is beaten by"}[v.outcome]


def summary_lines(data: dict) -> list[tuple[str, str, str, list[tuple[str, bool]]]]:
    """(method, split label, seeds × episodes, cells) of every row: what both table renderers print,
    the method named once above its splits."""
    from dct.analysis.compare import size_label

    out, last = [], None
    for k, row in enumerate(data["rows"]):
        name = row["method"] if row["method"] != last else ""
        last = row["method"]
        out.append((name, SPLIT_LABELS.get(row["split"], row["split"]), size_label(row["size"]), summary_cells(data, k)))
    return out


SHORT_HEADINGS = {"s_all": "S_i all", "s_all.iqm": "IQM", "s_all.mean": "mean", GAP: "gap", "s_mean": "S_i 2–5", "jerk_max": "jerk max", "min_gap": "gap min", "min_ttc": "TTC min",
                  "collisions": "coll.", "cut_pct": "cut %"}


def summary_table(data: dict, title: str | None = None, width: int | None = None):
    """A rich Table of summary_data: a method's splits on adjacent rows, each interval under its value,
    bold where CIs separate. Given the terminal `width` and too little of it, methods are numbered (the
    caption names them whole), split and size share a column, headings shorten and each interval bound
    gets a line of its own, and only the primary aggregate shows, so 80 columns hold it."""
    from rich.table import Table
    from rich.text import Text

    lines = summary_lines(data)
    cells_w = max((len(part) for *_, cells in lines for t, _ in cells for part in _two_lines(t)), default=5)
    label_w = max((len(m) for m, *_ in lines), default=6)
    compact = width is not None and label_w + 20 + len(data["scalars"]) * (cells_w + 3) > width
    names = list(dict.fromkeys(r["method"] for r in data["rows"]))
    legend = " · ".join(f"{n + 1}. {m}" for n, m in enumerate(names)) + "; " if compact else ""
    # narrow: only the primary aggregate (the other one is in --json)
    shown = [j for j, m in enumerate(data["scalars"]) if not compact or m["stat"] == data["stat"]]
    table = Table(title=title, caption=legend + summary_caption(data))
    if compact:
        table.add_column("Split")
    else:
        table.add_column("Method", min_width=label_w)
        table.add_column("Split", no_wrap=True)
        table.add_column("seeds × ep.", no_wrap=True)
    for meta in (data["scalars"][j] for j in shown):
        arrow = "↓" if meta["lower_is_better"] else "↑"
        table.add_column(f"{SHORT_HEADINGS.get(meta['key'], meta['label'])} {arrow}" if compact
                         else scalar_heading(meta), justify="right")  # fmt: skip
    for k, (method, _, size, all_cells) in enumerate(lines):
        if method and k:
            table.add_section()
        split = data["rows"][k]["split"]
        cells = [all_cells[j] for j in shown]
        if compact:
            texts = [Text("\n".join(_bounds(t)), style="bold" if bold else "") for t, bold in cells]
            number = names.index(data["rows"][k]["method"]) + 1  # the caption's legend names it whole
            table.add_row(Text(f"{number}. {split}\n{size.replace(' × ', '×')}"), *texts)
            continue
        texts = [Text("\n".join(_two_lines(t)), style="bold" if bold else "") for t, bold in cells]
        table.add_row(Text(method), Text(split), Text(size.replace(" × ", "×")), *texts)
    return table


def _two_lines(text: str) -> list[str]:
    """`0.1 [0.0, 0.2] (0 total; 0 ep. with any)` -> the value, then the interval and any totals."""
    value, _, rest = text.partition(" ")
    return [value, rest] if rest else [value]


def _bounds(text: str) -> list[str]:
    """The value, then one interval bound a line, then any totals."""
    value, _, rest = text.partition(" ")
    interval, _, totals = rest.partition(" (")
    out = [value, *(interval.replace(", ", ",\n").splitlines() if interval else [])]
    return out + ([f"({totals}"] if totals else [])
