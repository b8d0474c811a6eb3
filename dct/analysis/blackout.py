"""Blackout-suite rows (dct.loops.blackout.blackout_rows) as tables: one reference per (episode set, case),
shipped policies' seeds pooled into their family's mean with a seed-level interval, rows files merged, and
the verdict of which methods degrade gracefully.

A row is one (episode set, case, method) of the suite. The reference (tuned ACC) row has `reference: true`,
every other method's row `reference: false`; a rows file with a row lacking the flag is refused (an older
`dct stress --blackout --out` wrote it: it is run again, not guessed at). A shipped policy's row carries
`policy`, `family` and `seed`; a family row (`seeds` >= 2) is the mean over its seeds' rows, computed here,
never read: a rows file's family rows are dropped and recomputed from the seed rows it holds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from dct.analysis.stats import bootstrap_aggregate
from dct.core.errors import InputError

RATIO_KEYS = ("s_i", "worst_rms_jerk_mps3", "min_gap_m", "reconverge_s")
# the figures two references must share for ratios against them to sit in one table
_REFERENCE_FIGURES = ("episodes", "s_i", "worst_rms_jerk_mps3", "min_gap_m", "collisions", "reconverge_s")
GRACEFUL_RATIO = 1.0  # degrading gracefully: S_i at most this many times the reference's, in every case


def table_key(row: dict) -> tuple[str, str]:
    """(episode set, case): the table a row belongs to."""
    return row["episodes_set"], row["case"]


def ratio(x: float | None, ref: float | None) -> float | None:
    """x / ref; None where either is missing or ref is 0."""
    if x is None or ref is None or ref == 0:
        return None
    return x / ref


def _seed_rows(rows: Sequence[dict]) -> list[dict]:
    return [r for r in rows if r.get("policy") is not None and not r.get("reference")]


def family_row(seed_rows: Sequence[dict], reference: dict) -> dict:
    """The mean over a family's seeds of one (episode set, case): S_i's mean with a seed-level 95 %
    interval (a bootstrap over the seeds, dct.analysis.stats), worst-CAV jerk's mean, the smallest min gap,
    every collision, the worst re-convergence; each against the reference like a seed's row."""
    first = seed_rows[0]
    s_i = [r["s_i"] for r in seed_rows]
    row = {
        "episodes_set": first["episodes_set"], "case": first["case"],
        "method": f"{first['family']} (mean of {len(seed_rows)} seeds)", "sensors": first["sensors"],
        "family": first["family"], "learner": first.get("learner"), "seeds": len(seed_rows),
        "episodes": first["episodes"],
    }
    if any(v is None for v in s_i):
        row.update(s_i=None, s_i_lo=None, s_i_hi=None)
    else:
        est = bootstrap_aggregate(np.array(s_i, dtype=np.float64)[:, None])
        row.update(s_i=est.value, s_i_lo=est.lo, s_i_hi=est.hi)
    jerk = [r["worst_rms_jerk_mps3"] for r in seed_rows]
    gaps = [r["min_gap_m"] for r in seed_rows if r["min_gap_m"] is not None]
    row["worst_rms_jerk_mps3"] = None if any(v is None for v in jerk) else float(np.mean(jerk))
    row["min_gap_m"] = min(gaps) if gaps else None
    row["collisions"] = sum(r["collisions"] for r in seed_rows)
    if "reconverge_s" in first:
        times = [r.get("reconverge_s") for r in seed_rows]
        row["reconverge_s"] = None if any(t is None for t in times) else max(times)
        row["not_reconverged"] = sum(r.get("not_reconverged", 0) for r in seed_rows)
    row["ratio"] = {k: ratio(row.get(k), reference.get(k)) for k in RATIO_KEYS if k in row}
    return row


def with_family_means(rows: Sequence[dict]) -> list[dict]:
    """The rows, family rows dropped, with each table's family means (families with >= 2 seeds there)
    after its last row."""
    rows = [r for r in rows if r.get("seeds", 1) < 2]
    tables: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        tables.setdefault(table_key(r), []).append(r)
    out = []
    for table in tables.values():
        out += table
        reference = next((r for r in table if r.get("reference")), None)
        families: dict[str, list[dict]] = {}
        for r in _seed_rows(table):
            families.setdefault(r["family"], []).append(r)
        out += [family_row(members, reference or {}) for members in families.values() if len(members) >= 2]
    return out


def merge_rows(files: Sequence[tuple[str, Sequence[dict]]]) -> list[dict]:
    """One table set from several rows files ((name, rows) each): one reference per (episode set, case),
    the first file's, which every other file's must equal in its figures (ratios to different references
    share no table); each method once per table; tables in first-seen order, the reference first; family
    means recomputed (with_family_means). Raises InputError naming the file that does not fit."""
    tables: dict[tuple[str, str], dict] = {}  # key -> {"reference": (name, row), "rows": [...]}
    for name, rows in files:
        if not isinstance(rows, list) or not all(isinstance(r, dict) and _is_row(r) for r in rows):
            raise InputError(f"{name}: not blackout rows (a JSON list of `dct stress --blackout --out` rows)")
        if any("reference" not in r for r in rows if r.get("seeds", 1) < 2):
            raise InputError(f"{name}: its rows do not say which is the reference (no `reference` flag; an "
                             "older `dct stress --blackout --out` wrote them): run it again")
        for r in (r for r in rows if r.get("seeds", 1) < 2):
            table = tables.setdefault(table_key(r), {"reference": None, "rows": []})
            where = "/".join(table_key(r))
            if r["reference"]:
                if table["reference"] is None:
                    table["reference"] = (name, r)
                elif any(r.get(k) != table["reference"][1].get(k) for k in _REFERENCE_FIGURES):
                    raise InputError(f"{name}: its reference on {where} ({r['method']}) differs from "
                                     f"{table['reference'][0]}'s ({table['reference'][1]['method']}): ratios "
                                     "against different references do not share a table")
                continue
            if any(o["method"] == r["method"] for _, o in table["rows"]):
                raise InputError(f"{name}: {r['method']} on {where} is already in "
                                 f"{next(n for n, o in table['rows'] if o['method'] == r['method'])}")
            table["rows"].append((name, r))
    merged = []
    for key, table in tables.items():
        if table["reference"] is None:
            raise InputError(f"no reference row on {'/'.join(key)} in {', '.join(n for n, _ in files)}")
        merged += [table["reference"][1], *(r for _, r in table["rows"])]
    return with_family_means(merged)


def _is_row(r: dict) -> bool:
    return all(k in r for k in ("episodes_set", "case", "method", "s_i", "ratio"))


def shown_rows(rows: Sequence[dict]) -> list[dict]:
    """The rows a results table shows: the reference, every non-policy method, each family's mean where
    it has >= 2 seeds in that table and its one seed's row where it has one."""
    counts: dict[tuple[tuple[str, str], str], int] = {}
    for r in _seed_rows(rows):
        key = (table_key(r), r["family"])
        counts[key] = counts.get(key, 0) + 1
    return [r for r in rows if r.get("policy") is None or counts[(table_key(r), r["family"])] < 2]


def verdict(rows: Sequence[dict]) -> tuple[list[str], dict[str, list[tuple[tuple[str, str], float | None]]]]:
    """(methods that degrade gracefully, {method: [(table, S_i ratio) of each table it is above
    GRACEFUL_RATIO or unmeasured in]}) over the shown rows, methods in first-seen order: graceful = S_i at
    most GRACEFUL_RATIO x the reference's in every (episode set, case) of the rows."""
    shown = [r for r in shown_rows(rows) if not r.get("reference")]
    tables = list(dict.fromkeys(table_key(r) for r in rows))
    methods = list(dict.fromkeys(_family_label(r) for r in shown))
    graceful, not_graceful = [], {}
    for m in methods:
        by_table = {table_key(r): r["ratio"].get("s_i") for r in shown if _family_label(r) == m}
        bad = [(t, by_table.get(t)) for t in tables
               if by_table.get(t) is None or not math.isfinite(by_table[t]) or by_table[t] > GRACEFUL_RATIO]
        if bad:
            not_graceful[m] = bad
        else:
            graceful.append(m)
    return graceful, not_graceful


def _family_label(row: dict) -> str:
    """A method's name across tables: a policy's family (its mean or its one seed), else the row's method."""
    return row["family"] if row.get("family") else row["method"]
