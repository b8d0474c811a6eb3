"""The blackout results page (docs/results/blackout/README.md) from blackout-suite rows files: the verdict
line, the prose that defines the suite, the commands that made the rows and re-render the page, and one
table per (case, episode set) headed by the reference. `render_blackout_page` is pure: the same rows and
folder name give the same bytes (tests re-render the committed rows.json and compare)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import orjson

from dct.analysis.blackout import GRACEFUL_RATIO, merge_rows, shown_rows, table_key, verdict
from dct.methods import label

PAGE_FILE, ROWS_FILE = "README.md", "rows.json"
SET_TITLES = {"test": "test split", "brake": "emergency brake"}
RATIO_SPEC = ".2f"
_MAX_RATIO_DIGITS = 6


def s_i_ratio_text(q: float) -> str:
    """An S_i ratio as the page prints it: two decimals, and more where two would print the graceful bound
    (1.00) for a ratio that is not exactly it, so a printed 1.00× is always graceful and a ratio just above
    the bound never reads as it (the verdict compares the unrounded ratio, dct.analysis.blackout.verdict)."""
    bound = f"{GRACEFUL_RATIO:{RATIO_SPEC}}"
    text = f"{q:{RATIO_SPEC}}"
    if text != bound or q == GRACEFUL_RATIO:
        return text
    for digits in range(3, _MAX_RATIO_DIGITS + 1):
        text = f"{q:.{digits}f}"
        if float(text) != GRACEFUL_RATIO:
            return text
    # closer to the bound than the digits show: the side it is on, which is what the verdict reads
    return f"{'>' if q > GRACEFUL_RATIO else '<'}{GRACEFUL_RATIO:.{_MAX_RATIO_DIGITS}f}"

_INTRO_DCACC = """\
dCACC (Ploeg et al., IEEE T-ITS 16(1), 2015) is Ploeg's CACC law with the predecessor's acceleration
estimated by a Kalman filter on the radar gap and relative speed (`dct/controllers/kalman.py`); the
`kalman` degraded mode of the V2V controllers switches to that estimate when their held samples are
older than `max_age_ms` ([Graceful degradation](../../concepts/degradation.md)). The cases, episode sets and the re-convergence time are
defined in `dct/loops/blackout.py`."""

_TUNING = """\
dCACC's 24-trial study (trial 17 best): training-profile mean S_i 0.121 (default gains 0.468;
tuned ACC's study 0.138, tuned PATH's 0.094)."""

_TUNE_COMMAND = "dct tune recipes/paper/dcacc.yaml --set sim.backend=numpy --trials 24 -j 1   # -> recipes/paper/tuned/dcacc.yaml"

_DEFINITIONS = """\
Every case replaces the recipe's impairment loss (the Gilbert-Elliott layer); the C-V2X channel model
stays. Test split: the 42 NGSIM test leaders, channel seed 0. Emergency brake: `stress-brake-20-2`
(20 → 2 m/s at −3 m/s² from 15 s), channel seeds 0–2. `brake-blackout`: no packet from 18 s on, the
middle of the brake. `outage-5s`: no packet from 20 s to 25 s. Safety layer on (the recipes' default).
S_i: all-CAV mean of each CAV's mean over episodes; worst-CAV RMS jerk: the largest per-CAV mean;
min gap: the smallest over every CAV and episode. A method that uses no V2V has the same line in every case."""

_PLOEG = """\
Ploeg CACC's ACC-fallback gains (k_p 0.18, k_d 2.07) leave a real closed-loop pole at −0.094 1/s (near −k_p/k_d)
(a 10.7 s time constant): an outage excites it and it outlasts 10 s. Its kalman mode shares those gains.
`ploeg-cacc-kalman.yaml` takes the gains of a 24-trial study with `degraded: kalman` (k_p 1.41, k_d 2.49,
slowest pole −0.69 1/s) and dCACC's tuned filter (the study's own filter, tuned where V2V is mostly on,
gives 1.41× tuned ACC in a total blackout on the test split; the recipe's header has the figures)."""


_LQR = """\
`lqr (acc)` is `recipes/paper/lqr-cacc.yaml` (default weights, the method's default `degraded: acc`),
`lqr kalman` is `recipes/paper/tuned/lqr-cacc-kalman.yaml` (the same weights in the kalman mode, dCACC's
tuned filter). Its line barely moves from case to case: the Kalman estimate of the predecessor's
acceleration serves its gain as well as the held V2V sample does (radio on, test split, 3 channel seeds:
all-CAV S_i 0.1155 in the kalman mode, 0.1166 on the ACC fallback)."""


def display_name(row: dict) -> str:
    """A row's method in the tables and the verdict: a policy family with its learner and seed count."""
    if not row.get("family"):
        return row["method"]
    seeds = row.get("seeds", 1)
    count = "1 seed" if seeds < 2 else f"mean of {seeds} seeds"
    return f"{row['family']} ({label(row.get('learner', ''))}, {count})" if row.get("learner") else f"{row['family']} ({count})"


def _fmt(x: float | None, spec: str) -> str:
    return "—" if x is None else f"{x:{spec}}"


def _with_ratio(x: float | None, q: float | None, spec: str) -> str:
    return _fmt(x, spec) + ("" if q is None else f" ({q:{RATIO_SPEC}}×)")


def _s_i(row: dict) -> str:
    interval = f" [{row['s_i_lo']:.4f}, {row['s_i_hi']:.4f}]" if row.get("s_i_lo") is not None else ""
    q = row["ratio"].get("s_i")
    return _fmt(row["s_i"], ".4f") + interval + ("" if q is None else f" ({s_i_ratio_text(q)}×)")


def _reconverge(row: dict) -> str:
    if row.get("reconverge_s") is None:
        return f"never ({row.get('not_reconverged', 0)} ep.)"
    return f"{row['reconverge_s']:.1f}"


def _table(rows: Sequence[dict]) -> list[str]:
    outage = any("reconverge_s" in r for r in rows)
    head = ["method", "sensors", "S_i (× ACC)", "worst-CAV RMS jerk m/s³ (×)", "min gap m (×)", "collisions"]
    head += ["re-converge s (worst)"] if outage else []
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        q = r["ratio"]
        cells = [display_name(r), r.get("sensors", ""), _s_i(r),
                 _with_ratio(r["worst_rms_jerk_mps3"], q.get("worst_rms_jerk_mps3"), ".3f"),
                 _with_ratio(r["min_gap_m"], q.get("min_gap_m"), ".2f"), str(r["collisions"])]
        cells += [_reconverge(r)] if outage else []
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _where(tables: Sequence[tuple[str, str]]) -> str:
    """`total (test, brake), outage-5s (brake)`: the cases and, per case, its episode sets."""
    by_case: dict[str, list[str]] = {}
    for episodes, case in tables:
        by_case.setdefault(case, []).append(episodes)
    return ", ".join(f"{case} ({', '.join(sets)})" for case, sets in by_case.items())


def verdict_line(rows: Sequence[dict]) -> str:
    """The page's first line: which methods degrade gracefully (S_i ≤ 1.0× the reference's in every
    case and episode set) and which do not, each with its ratios where it is above and the cases."""
    graceful, not_graceful = verdict(rows)
    tables = list(dict.fromkeys(table_key(r) for r in rows))
    reference = next(r for r in rows if r.get("reference"))["method"]
    names = {(r["family"] if r.get("family") else r["method"]): display_name(r) for r in shown_rows(rows)}
    yes = ", ".join(names[m] for m in graceful) or "none"
    parts = []
    for m, bad in not_graceful.items():
        ratios = [q for _, q in bad if q is not None]
        low, high = (s_i_ratio_text(min(ratios)), s_i_ratio_text(max(ratios))) if ratios else ("", "")
        span = "" if not ratios else (f"{low}×" if low == high else f"{low}–{high}×")
        unmeasured = [t for t, q in bad if q is None]
        above = [t for t, q in bad if q is not None]
        what = [f"{span} in {'every case' if len(above) == len(tables) else _where(above)}"] if ratios else []
        what += [f"not measured in {_where(unmeasured)}"] if unmeasured else []
        parts.append(f"{names[m]} ({'; '.join(what)})")
    no = "; ".join(parts) or "none"
    return (f"**Degrade gracefully (S_i ≤ 1.0× {reference}'s in every case, on every episode set): {yes}. "
            f"Do not: {no}.**")


def _commands(rows: Sequence[dict]) -> list[str]:
    """The commands that made the rows (each non-reference row's `command`), first-seen order."""
    return list(dict.fromkeys(r["command"] for r in rows if not r.get("reference") and r.get("command")))


def page_folder(out: Path, here: Path) -> str:
    """The page's folder as its regenerate command names it: relative to `here` (the checkout one runs
    from) where it lies below it, else as given."""
    rel = os.path.relpath(Path(out).resolve(), Path(here).resolve())
    return Path(rel if not rel.startswith("..") else out).as_posix()


def _and(names: Sequence[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _sensors_prose(shown: Sequence[dict]) -> str:
    methods = [r for r in shown if not r.get("reference")]
    no_v2v = list(dict.fromkeys(display_name(r) for r in shown if "V2V" not in r.get("sensors", "")))
    radar = all("radar" in r.get("sensors", "") for r in shown)
    first = ("Every method here senses the predecessor by radar; the sensors column says which also use V2V"
             if radar else "The sensors column says what each method senses")
    if no_v2v and methods:
        first += f" ({_and(no_v2v)} {'does' if len(no_v2v) == 1 else 'do'} not, so {'its line is' if len(no_v2v) == 1 else 'their lines are'} the same in every case)"
    families = list(dict.fromkeys(display_name(r) for r in methods if r.get("family")))
    learned = ("The learned lines are shipped policies (`dct policies` lists each, its recipe says how it was "
               f"trained): {', '.join(families)}. A family with several seeds shows the mean over its seeds, S_i "
               "with a seed-level 95 % interval (a bootstrap over the seeds); rows.json holds each seed's lines."
               if families else "No learner is in these tables.")
    return (f"{first}. {learned} The paper-faithful learners sense no radar (`V2V only (paper-faithful)` in "
            "`dct policies` and the yardstick tables) and are blind when V2V dies.")


def _reconverge_prose(rows: Sequence[dict]) -> str:
    outage = [r for r in rows if r["case"] == "outage-5s"]
    sets = list(dict.fromkeys(r["episodes_set"] for r in outage))
    by_method: dict[str, dict[str, str]] = {}
    for r in outage:
        value = "never" if r.get("reconverge_s") is None else f"{r['reconverge_s']:.1f} s"
        by_method.setdefault(display_name(r), {})[r["episodes_set"]] = value
    parts = [f"{m} {' / '.join(v.get(s, '—') for s in sets)}" for m, v in by_method.items()]
    return (f"Re-convergence after the 5 s outage (worst episode; {' / '.join(SET_TITLES.get(s, s) for s in sets)}): "
            + "; ".join(parts) + ".")


def _safety_prose(rows: Sequence[dict]) -> str:
    hits = sum(r["collisions"] for r in rows)
    gaps = [r["min_gap_m"] for r in rows if r["min_gap_m"] is not None]
    smallest = f"the smallest gap is {min(gaps):.2f} m" if gaps else "no gap was measured"
    return ("Nothing collides anywhere; " if hits == 0 else f"{hits} collisions in all; ") + smallest + "."


def render_blackout_page(rows: Sequence[dict], folder: str) -> str:
    """The page's Markdown from merged rows (dct.analysis.blackout.merge_rows), its regenerate command
    naming `folder` (page_folder)."""
    shown = shown_rows(rows)
    measured = "\n".join([_TUNE_COMMAND, *_commands(rows)])
    lines = [
        "# Blackout suite: every method when V2V dies", "",
        verdict_line(rows), "",
        _sensors_prose(shown), "",
        _INTRO_DCACC, "",
        "How it was measured (numpy backend, 2-core CPU machine, nothing is registered); each line's `--out FILE` "
        "writes its rows, every line beside the reference's (tuned ACC, `recipes/paper/tuned/acc.yaml`) on the "
        "same episodes:", "",
        "```", measured, "```", "",
        f"`dct stress --blackout-page FILE [--blackout-page FILE ...] --out {folder}` renders this page from "
        f"such files and writes `{ROWS_FILE}` beside it, every row (each seed's too); the page is regenerated "
        "from it with", "",
        "```", f"dct stress --blackout-page {folder}/{ROWS_FILE} --out {folder}", "```", "",
        _TUNING, "",
        _DEFINITIONS + " " + _safety_prose(rows), "",
        _reconverge_prose(shown), "",
        _PLOEG, "",
        _LQR, "",
    ]
    tables: dict[tuple[str, str], list[dict]] = {}
    for r in shown:
        tables.setdefault(table_key(r), []).append(r)
    for (episodes, case), table in tables.items():
        lines += [f"**{case}**, {SET_TITLES.get(episodes, episodes)} ({table[0]['episodes']} episodes)", ""]
        lines += [*_table(table), ""]
    return "\n".join(lines)


def rows_json(rows: Sequence[dict]) -> bytes:
    return orjson.dumps(list(rows), option=orjson.OPT_INDENT_2) + b"\n"


def write_blackout_page(files: Sequence[tuple[str, Sequence[dict]]], out: Path, here: Path) -> Path:
    """Merge rows files ((name, rows) each), then write out/README.md and out/rows.json (every merged row),
    the page naming `out` relative to `here`; nothing is written when a file does not fit (merge_rows'
    InputError)."""
    rows = merge_rows(files)
    page, data = render_blackout_page(rows, page_folder(out, here)), rows_json(rows)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / ROWS_FILE).write_bytes(data)
    (out / PAGE_FILE).write_text(page, encoding="utf-8")
    return out / PAGE_FILE
