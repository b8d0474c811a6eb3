"""The regime report: every method of a regime sweep (one with a `regime` axis) on every regime.

Each (regime, algo axis value) is one table row. Its figures are the yardstick records' (dct.report.yardsticks:
all-CAV mean S_i with a stratified bootstrap CI over seeds, or over episodes where a row has one seed;
the secondary CAV2-5 mean, worst-CAV RMS jerk, min gap, collisions), computed from each finished cell's
metrics.json. The gap to the bound is against the regime's oracle-preview row on the same seeds (the
seed also draws the initial gaps and the lags, so a gap is only taken where the bound ran every seed the
row ran). A row nothing finished of says why: its training is pending, or its evaluation is. A row with
fewer seeds or test episodes than the sweep plans is marked as a lower budget wherever it is shown. A row
whose gains come from a `dct tune` result says where they were tuned (the sweep's algo_origins): "tuned
on this regime", or e.g. "paper-tuned gains" where they were tuned in another setting; the method itself
is the registry's (its label), whatever the variant is called.

`regime_report` returns the records (tests and the README read those, or records.json); `render_markdown`
and `render_figure` draw them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import orjson

from dct.analysis.bound import TEST, TRAIN, gap_to_bound
from dct.core.errors import DctError
from dct.methods import BOUND, METHODS, YARDSTICKS, is_proposed, label, senses
from dct.report.markdown import md_table
from dct.report.rows import find_or_none
from dct.report.yardsticks import (
    RowRuns,
    SplitFigures,
    YardstickRecord,
    kind_of,
    paired_difference,
    records_of,
    split_figures,
)
from dct.sweep import SweepState, format_value
from dct.sweep.spec import REGIME_AXIS

TRAINING_PENDING = "not run (training pending)"
EVAL_PENDING = "not run (evaluation pending)"
LOWER_BUDGET = "†"  # after a figure: fewer seeds or test episodes than the sweep plans
ELSEWHERE = "‡"  # in a matrix row tuned per regime: this regime's gains were tuned in another setting
TUNED_HERE = "tuned on this regime"
UNTUNED = "untuned gains"  # a per-regime entry's inline section (`default: {name: lqr-cacc}`): its defaults
UNRECORDED = "gains from another setting"  # cells of a sweep that predates algo_origins
# what the verdict measures DCT-MARL against: the deployable yardsticks (lqr-cacc, dmpc-cacc)
YARDSTICK_NAMES = tuple(m for m in YARDSTICKS if not METHODS[m].oracle)


@dataclass(frozen=True)
class RegimeRow:
    """One method on one regime: its record once any cell finished, else why not."""

    regime: str
    algo: str  # the algo axis value (`path-cacc-tuned`, `oracle-preview`)
    label: str
    method: str
    kind: str
    planned_seeds: int
    planned_episodes: int  # test (or, without a test split, eval) episodes per seed the regime's recipe plans
    split: str
    record: YardstickRecord | None
    pending: str | None  # TRAINING_PENDING / EVAL_PENDING where nothing finished
    # where its gains were tuned: TUNED_HERE, the other setting's name (`paper`), None: no `dct tune` result
    gains: str | None = None

    @property
    def figures(self) -> SplitFigures | None:
        return self.record.splits.get(self.split) if self.record else None

    @property
    def lower_budget(self) -> bool:
        f = self.figures
        return f is not None and (self.record.seeds < self.planned_seeds or f.episodes < self.planned_episodes)

    @property
    def budget(self) -> str:
        """`3 × 42` or, below plan, `1 of 3 seeds × 6 of 42 ep. †`."""
        f = self.figures
        if f is None:
            return f"0 of {self.planned_seeds}"
        seeds = f"{self.record.seeds}" if self.record.seeds == self.planned_seeds else f"{self.record.seeds} of {self.planned_seeds} seeds"
        eps = f"{f.episodes}" if f.episodes == self.planned_episodes else f"{f.episodes} of {self.planned_episodes} ep."
        return f"{seeds} × {eps}" + (f" {LOWER_BUDGET}" if self.lower_budget else "")


@dataclass(frozen=True)
class RegimeReport:
    """Every row of every regime, regimes and algo values in the sweep file's order."""

    sweeps: list[str]
    regimes: list[str]
    algos: list[str]
    rows: dict[tuple[str, str], RegimeRow]
    split: str

    def row(self, regime: str, algo: str) -> RegimeRow:
        return self.rows[(regime, algo)]


def _gains(state: SweepState, algo_value, regime: str) -> str | None:
    """TUNED_HERE, the setting the row's gains were tuned in (`paper`), UNTUNED (a per-regime entry's inline
    section), or None (no `dct tune` result, or a sweep created before its algo_origins were recorded)."""
    origin = state.spec.algo_origin(algo_value, regime)
    if origin is not None and origin.get("file", "") is None:
        return UNTUNED
    if origin is None or not origin.get("tuned"):
        return None
    return TUNED_HERE if origin.get("here") else str(origin.get("setting"))


def row_label(method: str, variant: str | None, gains: str | None) -> str:
    """`ACC, paper-tuned gains`, `PATH CACC, tuned on this regime`; without a known origin, the method's
    registry label and its algo_files variant (`ACC tuned`)."""
    if gains is None:
        return label(method) + (f" {variant}" if variant else "")
    return f"{label(method)}, {gains if gains in (TUNED_HERE, UNTUNED) else f'{gains}-tuned gains'}"


def _planned_episodes(recipe: dict, split: str) -> int:
    """Episodes per seed a recipe plans on `split` (test: the test split's leaders it lists or names). The plan
    is the regime's own recipe, as the sweep file names it: a `--set` given when the sweep was created (fewer
    leaders, say) is a lower budget, not a new plan."""
    from dct.data.splits import eval_refs, split_of

    ev = recipe.get("eval") or {}
    refs = eval_refs(list(ev.get("profiles") or ["i80_0400_veh2139"]), list(ev.get("splits") or []))
    wanted = [r for r in refs if (split_of(r) == TEST) == (split == TEST)]
    return len(wanted) * len(ev.get("seeds") or [0])


def is_regime_sweep(state: SweepState) -> bool:
    return REGIME_AXIS in state.spec.axes


def regime_report(states: Sequence[SweepState], runs_dir: Path, skipped: list[str] | None = None) -> RegimeReport:
    """The rows of regime sweeps from their finished cells' metrics.json (several sweeps of one grid add
    their cells together: a row pools every finished seed it has)."""
    if not states or not all(is_regime_sweep(s) for s in states):
        raise DctError("a regime report takes sweeps with a regime axis only (report other sweeps apart)")
    regimes: list[str] = []
    algos: list[str] = []
    found: dict[tuple[str, str], dict] = {}
    for state in states:
        for cell in state.cells:
            regime = format_value(cell["values"][REGIME_AXIS])
            _, eval_recipe = state.recipes(cell["key"])
            method = (eval_recipe.get("algo") or {}).get("name", "?")
            algo_value = cell["values"].get("algo", method)
            algo = format_value(algo_value)
            regimes += [regime] if regime not in regimes else []
            algos += [algo] if algo not in algos else []
            gains = _gains(state, algo_value, regime)
            entry = found.setdefault((regime, algo), {
                "method": method, "label": row_label(method, state.spec.algo_variant(algo_value), gains),
                "gains": gains, "seeds": set(), "runs": [],
                "training": False, "plan": state.spec.regimes.get(regime, eval_recipe),
                "radar": bool((eval_recipe.get("platoon") or {}).get("radar", False)),
                "residual": (eval_recipe.get("algo") or {}).get("residual") is not None,
            })  # fmt: skip
            entry["seeds"].add(format_value(cell["values"].get("seed", 0)))
            group = state.groups.get(cell["group"], {})
            if cell["status"] != "done":
                entry["training"] |= bool(group.get("learning")) and group.get("train_status") != "done"
                continue
            run = find_or_none(runs_dir, cell.get("run"), skipped)
            if run is None or not (run.dir / "metrics.json").is_file():
                continue
            seed = format_value(cell["values"].get("seed", 0))
            if any(s == seed for s, _, _ in entry["runs"]):
                continue  # one run per seed: the first sweep's
            entry["runs"].append((seed, run.id, orjson.loads((run.dir / "metrics.json").read_bytes())))
    split = TEST if any(_has_split(m, TEST) for e in found.values() for _, _, m in e["runs"]) else TRAIN
    rows: dict[tuple[str, str], RegimeRow] = {}
    for regime in regimes:
        here = {algo: e for (r, algo), e in found.items() if r == regime}
        with_runs = {algo: RowRuns(e["method"], senses(e["method"], e["radar"], e["residual"]), sorted(e["runs"]))
                     for algo, e in here.items() if e["runs"]}  # fmt: skip
        records = {algo: rec for algo, rec in zip(with_runs, records_of(with_runs), strict=True)}
        records = _matched_gaps(records, with_runs, split)
        for algo, e in here.items():
            rec = records.get(algo)
            if rec is not None and split not in rec.splits:
                rec = None
            pending = None if rec is not None else TRAINING_PENDING if e["training"] else EVAL_PENDING
            rows[(regime, algo)] = RegimeRow(
                regime=regime, algo=algo, label=e["label"], method=e["method"], kind=kind_of(e["method"]),
                planned_seeds=len(e["seeds"]), planned_episodes=_planned_episodes(e["plan"], split), split=split,
                record=rec, pending=pending, gains=e["gains"],
            )  # fmt: skip
    return RegimeReport([s.id for s in states], regimes, algos, rows, split)


def _has_split(metrics: dict, split: str) -> bool:
    return any((ep.get("split") or TRAIN) == split for ep in metrics.get("per_episode") or [])


def _matched_gaps(records: dict[str, YardstickRecord], runs: dict[str, RowRuns], split: str) -> dict[str, YardstickRecord]:
    """Each row's gap to the bound, the bound taken over the same seeds as the row (None where the bound
    lacks one of them)."""
    bound = next((algo for algo, r in records.items() if r.method == BOUND), None)
    bound_runs = {seed: m for seed, _, m in runs[bound].runs} if bound else {}
    out = {}
    for algo, rec in records.items():
        f = rec.splits.get(split)
        if f is None:
            out[algo] = rec
            continue
        gap = None
        if bound_runs and all(s in bound_runs for s in rec.sources):
            b = split_figures([bound_runs[s] for s in rec.sources], split)
            gap = gap_to_bound(f.s_all, b.s_all if b else None)
        out[algo] = replace(rec, splits={**rec.splits, split: replace(f, gap_to_bound=gap)})
    return out


# --------------------------------------------------------------------------- sentences
def _est(f: SplitFigures):
    from dct.analysis.stats import Estimate

    return Estimate(f.s_all, f.s_lo, f.s_hi)


def _num(x: float | None, digits: int = 4) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _interval(f: SplitFigures) -> str:
    if not (math.isfinite(f.s_lo) and math.isfinite(f.s_hi)) or f.s_lo == f.s_hi:
        return _num(f.s_all)
    return f"{_num(f.s_all)} [{_num(f.s_lo)}, {_num(f.s_hi)}]"


def _gap(f: SplitFigures | None) -> str:
    return "—" if f is None or f.gap_to_bound is None else f"{100 * f.gap_to_bound:+.1f} %"


def _ran(report: RegimeReport, regime: str) -> list[RegimeRow]:
    return [r for a in report.algos if (r := report.rows.get((regime, a))) is not None and r.figures is not None]


def beats(a: RegimeRow, b: RegimeRow) -> bool:
    """a's all-CAV S_i interval lies wholly below b's (seed-level CIs separate)."""
    return _est(a.figures).separated(_est(b.figures), lower_is_better=True)


def _versus(a: RegimeRow, b: RegimeRow) -> str:
    """`0.0123 (21.4 %) below LABEL (0.0575 [...]); the 95 % CIs separate (paired difference ...)`: a, the
    better, against b."""
    fa, fb = a.figures, b.figures
    diff = fb.s_all - fa.s_all
    rel = f" ({100 * diff / fb.s_all:.1f} %)" if fb.s_all > 0 else ""
    out = f"{diff:.4f}{rel} below the runner-up, {b.label} ({_interval(fb)}); the 95 % CIs {'separate' if beats(a, b) else 'overlap'}"
    if a.record.sources == b.record.sources:
        d = paired_difference(fa, fb)
        if d is not None:
            zero = "excludes" if d.hi < 0 or d.lo > 0 else "includes"
            out += (f" (paired difference over the same {fa.episodes} episodes {d.value:+.4f} [{d.lo:+.4f}, "
                    f"{d.hi:+.4f}], which {zero} zero)")  # fmt: skip
            if zero == "includes" and beats(a, b):
                # seed-level intervals of two near-deterministic controllers can be narrower than the
                # episodes' own spread: the pairing is what says whether these episodes tell them apart
                out += ": the episodes do not tell the two apart"
    return out


def regime_paragraph(report: RegimeReport, regime: str) -> str:
    """One paragraph: which deployable method wins on the regime, by how much, whether the CIs separate;
    where the bound and the oracle-lqr reference stand; where DCT-MARL stands against the yardsticks."""
    ran = _ran(report, regime)
    deployable = sorted((r for r in ran if r.kind != "oracle"), key=lambda r: r.figures.s_all)
    parts = []
    if not deployable:
        parts.append(f"No deployable method has finished on {regime} yet.")
    else:
        w = deployable[0]
        text = f"On {regime}, **{w.label}** has the lowest all-CAV mean S_i, {_interval(w.figures)}"
        text += f" ({_gap(w.figures)} from the bound)" if w.figures.gap_to_bound is not None else ""
        if len(deployable) > 1:
            text += ", " + _versus(w, deployable[1])
        parts.append(text + ".")
    bound = next((r for r in ran if r.method == BOUND), None)
    if bound is not None:
        others = [f"{r.label} {_gap(r.figures)}" for r in ran if r.kind == "oracle" and r.method != BOUND]
        parts.append(f"The preview bound is {_interval(bound.figures)}" + (f" ({', '.join(others)})." if others else "."))
    else:
        parts.append("The preview bound has not run here: no gap to it.")
    parts += _learner_sentences(report, regime)
    if any(r.lower_budget for r in ran):
        parts.append(f"Rows marked {LOWER_BUDGET} ran below the sweep's plan (see their seeds × episodes).")
    return " ".join(parts)


def _learner_sentences(report: RegimeReport, regime: str) -> list[str]:
    out = []
    yard = [report.rows.get((regime, a)) for a in report.algos]
    yard = [r for r in yard if r is not None and r.method in YARDSTICK_NAMES and r.figures is not None]
    for algo in report.algos:
        row = report.rows.get((regime, algo))
        if row is None or not is_proposed(row.method):
            continue
        if row.figures is None:
            out.append(f"{row.label}: {row.pending}.")
            continue
        if len(yard) < len(YARDSTICK_NAMES):
            out.append(f"{row.label} ran, but not every yardstick did: no verdict.")
            continue
        won = [y.label for y in yard if beats(row, y)]
        if len(won) == len(yard):
            out.append(f"**{row.label} beats {' and '.join(y.label for y in yard)} with separated CIs.**")
        else:
            out.append(f"{row.label} does not beat {' and '.join(y.label for y in yard if y.label not in won)} with "
                       f"separated CIs ({_interval(row.figures)}).")  # fmt: skip
    return out


def verdict_line(report: RegimeReport) -> str:
    """Where DCT-MARL (any variant) beats both yardsticks with separated CIs, said plainly."""
    wins, judged, pending = [], [], []
    for regime in report.regimes:
        rows = [report.rows[(regime, a)] for a in report.algos if (regime, a) in report.rows]
        mine = [r for r in rows if is_proposed(r.method)]
        yard = [r for r in rows if r.method in YARDSTICK_NAMES and r.figures is not None]
        if not any(r.figures is not None for r in mine) or len(yard) < len(YARDSTICK_NAMES):
            pending.append(regime)
            continue
        judged.append(regime)
        won = [f"{r.label}" for r in mine if r.figures is not None and all(beats(r, y) for y in yard)]
        if won:
            wins.append(f"{regime} ({', '.join(won)})")
    names = " and ".join(YARDSTICK_NAMES)
    if wins:
        head = f"**DCT-MARL beats {names} with separated CIs on {', '.join(wins)}**"
    elif judged:
        head = f"**DCT-MARL beats {names} with separated CIs nowhere** (of {len(judged)} regimes where it ran)"
    else:
        head = f"**No DCT-MARL cell has run yet: no verdict against {names}**"
    tail = f"; {len(pending)} of {len(report.regimes)} regimes wait for its trainings or the yardsticks" if pending else ""
    return head + tail + "."


# --------------------------------------------------------------------------- the page
def _mixed(report: RegimeReport, algo: str) -> bool:
    """The algo's gains were tuned on some regimes and come from another setting on others: its matrix row
    marks the latter (ELSEWHERE)."""
    gains = {r.gains for (_, a), r in report.rows.items() if a == algo}
    return TUNED_HERE in gains and len(gains) > 1


def _cell(row: RegimeRow | None, what: str, mixed: bool = False) -> str:
    if row is None:
        return "—"
    f = row.figures
    if f is None:
        return row.pending or EVAL_PENDING
    text = _interval(f) if what == "s" else _gap(f)
    text += f" {ELSEWHERE}" if mixed and row.gains != TUNED_HERE else ""
    return text + (f" {LOWER_BUDGET}" if row.lower_budget else "")


def _labels(report: RegimeReport) -> dict[str, str]:
    """Each algo's matrix label: its rows' label where they share one; for a method tuned per regime,
    `PATH CACC, tuned on this regime (‡: quickstart-tuned gains)` (‡ marks the other regimes' cells)."""
    rows: dict[str, list[RegimeRow]] = {}
    for (_, algo), row in report.rows.items():
        rows.setdefault(algo, []).append(row)
    out = {}
    for algo, mine in rows.items():
        labels = list(dict.fromkeys(r.label for r in mine))
        if len(labels) == 1 or not _mixed(report, algo):
            out[algo] = labels[0]
            continue
        first = mine[0]
        others = sorted({r.gains for r in mine if r.gains != TUNED_HERE}, key=str)
        # None: a sweep created before algo_origins were recorded, so where those gains come from is unknown
        # (a paper-tuned file as often as a method's defaults): saying "untuned" would be a guess
        said = ", ".join(UNRECORDED if g is None else g if g == UNTUNED else f"{g}-tuned gains" for g in others)
        out[algo] = f"{row_label(first.method, None, TUNED_HERE)} ({ELSEWHERE}: {said})"
    return out


def strip_runs_dir(command: str) -> str:
    """A command as the page prints it: without the --runs-dir of the machine it ran on."""
    return re.sub(r"\s--runs-dir(=|\s+)\S+", "", command)


def budget_lines(states: Sequence[SweepState]) -> list[str]:
    """What each sweep changed of its file's plan when it was created (its --set and --axis), said plainly."""
    out = []
    for state in states:
        given = [*(f"--set {o}" for o in state.data.get("cli_overrides") or []),
                 *(f"--axis {a}" for a in state.data.get("cli_axes") or [])]  # fmt: skip
        if given:
            out.append(f"Sweep {state.id} ran at a lower budget than {state.data.get('sweep_file')} plans: "
                       f"{'; '.join(f'`{g}`' for g in given)}. Its rows are marked {LOWER_BUDGET}, with the seeds "
                       "and episodes they have against the plan.")  # fmt: skip
    return out


def render_markdown(report: RegimeReport, commands: Sequence[str], *, split_name: str,
                    budget: Sequence[str] = ()) -> str:  # fmt: skip
    """The results page: verdict, the two methods × regimes matrices, the figure, a section per regime."""
    labels = _labels(report)
    out = ["# Regimes where the radio matters: every method on every regime", "",
           "Generated by these commands (the sweep's, then this page's); the runs live outside the repository: "
           "give both the same `--runs-dir DIR` (or `DCT_RUNS_DIR`). Rerunning the last line regenerates the page "
           "from the registry; `dct sweep --resume ID` fills the cells still pending.", "", "```",
           *[strip_runs_dir(c) for c in commands], "```", "",
           f"Sweeps: {', '.join(report.sweeps)}. Every figure is from the cells' metrics.json on the {split_name}: "
           "the headline is the mean S_i over **all** CAVs (CAV2 onwards is a secondary column below: it can be "
           "lowered by sacrificing CAV1). Intervals: 95 % stratified bootstrap over seeds within each episode "
           "where a row has several seeds, over episodes where it has one (so a one-seed interval is the spread "
           "of the leaders, not of the method). Gap to bound: (S - S_preview) / S_preview against the regime's "
           "oracle-preview on the same seeds. Learner cells not trained yet read "
           f"\"{TRAINING_PENDING}\"; cells whose evaluation has not run yet \"{EVAL_PENDING}\". "
           f"{LOWER_BUDGET}: the row ran below the sweep's plan (fewer seeds or test episodes; each regime's table "
           "gives seeds × episodes). A classical row says where its gains were tuned: \"tuned on this regime\" "
           "(`dct tune` on that regime's recipe), or the setting they were tuned in (\"paper-tuned gains\"); in "
           f"a row tuned on some regimes only, {ELSEWHERE} marks the regimes where its gains come from that other "
           "setting. The radio weight of each regime: `docs/results/regimes/`.",
           "", *(line for b in budget for line in (b, "")), verdict_line(report), ""]  # fmt: skip
    header = ["Method", *report.regimes]
    out += [f"## All-CAV mean S_i, {split_name} [95 % CI]", ""]
    out += md_table(header, [[labels[a], *(_cell(report.rows.get((g, a)), "s", _mixed(report, a)) for g in report.regimes)]
                              for a in report.algos])  # fmt: skip
    out += ["## Gap to the preview bound (all-CAV mean S_i)", ""]
    out += md_table(header, [[labels[a], *(_cell(report.rows.get((g, a)), "gap", _mixed(report, a)) for g in report.regimes)]
                              for a in report.algos])  # fmt: skip
    out += ["![gap to the preview bound per regime](gap_to_bound.png)", ""]
    for regime in report.regimes:
        out += [f"## {regime}", "", regime_paragraph(report, regime), ""]
        out += md_table(
            ["Method", "kind", "information", "seeds × ep.", "S_i all CAVs [95 % CI]", "gap to bound",
             "S_i CAV2–5 (secondary)", "worst-CAV RMS jerk [m/s³]", "min gap [m]", "collisions"],
            [_detail(report.rows[(regime, a)]) for a in report.algos if (regime, a) in report.rows],
        )  # fmt: skip
    return "\n".join(out).rstrip() + "\n"


def _detail(row: RegimeRow) -> list[str]:
    f = row.figures
    info = row.record.information if row.record else (METHODS[row.method].senses if row.method in METHODS else "")
    if f is None:
        return [row.label, row.kind, info, row.budget, row.pending or EVAL_PENDING, "—", "—", "—", "—", "—"]
    return [row.label, row.kind, info, row.budget, _interval(f), _gap(f), _num(f.s_cav2_5),
            _num(f.worst_jerk_mps3, 3), _num(f.min_gap_m, 2), str(f.collisions)]


def records_json(report: RegimeReport) -> bytes:
    """Every row as data (tests and the README read this, never the Markdown)."""
    rows = [{"regime": r.regime, "algo": r.algo, "label": r.label, "method": r.method, "kind": r.kind,
             "planned_seeds": r.planned_seeds, "planned_episodes": r.planned_episodes, "split": r.split,
             "lower_budget": r.lower_budget, "pending": r.pending, "gains": r.gains,
             "record": asdict(r.record) if r.record else None}
            for r in report.rows.values()]  # fmt: skip
    return orjson.dumps({"sweeps": report.sweeps, "split": report.split, "rows": rows},
                        option=orjson.OPT_INDENT_2 | orjson.OPT_SERIALIZE_NUMPY)


def render_figure(report: RegimeReport, path) -> Path:
    """Methods × regimes (the bound itself left out), each cell's colour its gap to the bound (log scale),
    its text the gap in %; grey where the cell has no gap yet."""
    import numpy as np
    from matplotlib.colors import LogNorm

    from dct.analysis.figures import new_figure, save_figure

    labels = _labels(report)
    algos = [a for a in report.algos if not any(r.method == BOUND for (_, x), r in report.rows.items() if x == a)]
    gaps = np.full((len(algos), len(report.regimes)), np.nan)
    for i, a in enumerate(algos):
        for j, g in enumerate(report.regimes):
            f = report.rows[(g, a)].figures if (g, a) in report.rows else None
            if f is not None and f.gap_to_bound is not None:
                gaps[i, j] = 100 * f.gap_to_bound
    fig = new_figure(1.0 * len(report.regimes) + 3.0, 0.42 * len(algos) + 2.2)
    ax = fig.add_subplot()
    ax.set_facecolor("0.85")
    shown = np.where(np.isfinite(gaps), np.maximum(gaps, 0.1), np.nan)
    finite = shown[np.isfinite(shown)]
    norm = LogNorm(vmin=max(0.1, float(finite.min())) if finite.size else 0.1,
                   vmax=float(finite.max()) if finite.size and finite.max() > 0.1 else 1.0)  # fmt: skip
    image = ax.imshow(np.ma.masked_invalid(shown), cmap="viridis_r", norm=norm, aspect="auto")
    for i in range(gaps.shape[0]):
        for j in range(gaps.shape[1]):
            row = report.rows.get((report.regimes[j], algos[i]))
            if np.isfinite(gaps[i, j]):
                text = f"{gaps[i, j]:.0f}" + (LOWER_BUDGET if row is not None and row.lower_budget else "")
            else:
                text = "train" if row is not None and row.pending == TRAINING_PENDING else "·"
            ax.text(j, i, text, ha="center", va="center", fontsize=7,
                    color="white" if np.isfinite(gaps[i, j]) and norm(shown[i, j]) > 0.6 else "black")  # fmt: skip
    ax.set_xticks(range(len(report.regimes)), report.regimes, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(algos)), [labels[a] for a in algos], fontsize=8)
    fig.colorbar(image, ax=ax, label="gap to the preview bound [%] (log scale)")
    ax.set_title(f"Gap to the perfect-preview bound per regime, all-CAV mean S_i ({report.split} split)\n"
                 f"'train': training pending; '·': not run yet; {LOWER_BUDGET}: below the planned budget", fontsize=9)
    return save_figure(fig, path)
