"""`make bench`'s table: each bench's --summary rows come back as one Markdown row each, with the
verdict the bench gave (benchmarks/summary.py, benchmarks/run_all.py)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).parents[1] / "benchmarks"


def test_summary_rows_become_one_table_row_each(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    for name in ("summary", "run_all"):
        sys.modules.pop(name, None)
    import run_all
    import summary

    path = tmp_path / "rows.jsonl"
    summary.add_row(None, "ignored", 1.0, "", None, "no file: nothing written")
    assert not path.exists()
    summary.add_row(path, "logging on vs off, E = 42", 1.0834, "<= 1.10", True, "1.3 vs 1.2 s")
    summary.add_row(path, "dct --help vs python -c pass", 12.3456, "", None, "0.3 vs 0.02 s")
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    assert [r["ratio"] for r in rows] == [1.083, 12.346]
    assert rows[0]["detail"].startswith("1.3 vs 1.2 s; load ")
    lines = run_all.table(rows).splitlines()
    assert lines[0].startswith("| what | ratio | target | met |") and len(lines) == 4
    assert lines[2].startswith("| logging on vs off, E = 42 | 1.08x | <= 1.10 | yes |")
    assert lines[3].startswith("| dct --help vs python -c pass | 12.35x | — | — |")
