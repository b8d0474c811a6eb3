"""`make bench`: the benchmarks behind issue 35's ratios, each measured within its own run, then one
table of them: the compiled against the numpy env step, the budgeted episode against its 0.19 s target,
logging on against off at E = 42, and `dct --help` against `python -c pass` (and against the
typer/rich/pydantic import it is held to).

    python benchmarks/run_all.py           # those four benches, their own output, then the table
    python benchmarks/run_all.py --all     # then every other bench_*.py in this folder as well

Each bench prints its own figures as it goes; the table at the end gathers the headline ratio of each
(benchmarks/summary.py) with what it is made of and the load average when it was taken. On a shared
machine, run it under `nice` and read the load beside each ratio.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
# the ratios: (script, its arguments); bench_eval's E = 1 classical episodes are not among them
RATIOS = [
    ("bench_kernel.py", []),
    ("bench_eval.py", ["--skip-e1"]),
    ("bench_cli.py", []),
]


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def table(rows: list[dict]) -> str:
    """The rows as one Markdown table (what, ratio, target, met, what the ratio is made of)."""
    out = ["| what | ratio | target | met | made of |", "|---|---|---|---|---|"]
    for r in rows:
        met = "—" if r["met"] is None else ("yes" if r["met"] else "no")
        out.append(f"| {r['what']} | {r['ratio']:.2f}x | {r['target'] or '—'} | {met} | {r['detail']} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--all", action="store_true", help="also run every other bench_*.py (long: training benches)")
    args = ap.parse_args()
    failed = []
    with tempfile.TemporaryDirectory(prefix="dct-bench-") as tmp:
        summary = Path(tmp) / "summary.jsonl"
        for script, extra in RATIOS:
            print(f"\n=== {script} {' '.join(extra)} ===", flush=True)
            if subprocess.run([sys.executable, str(HERE / script), *extra, "--summary", str(summary)]).returncode:
                failed.append(script)
        rows = [json.loads(line) for line in summary.read_text().splitlines()] if summary.exists() else []
    if args.all:
        done = {script for script, _ in RATIOS}
        for script in sorted(HERE.glob("bench_*.py")):
            if script.name not in done:
                print(f"\n=== {script.name} ===", flush=True)
                if subprocess.run([sys.executable, str(script)]).returncode:
                    failed.append(script.name)
    print(f"\nissue 35's ratios, each measured within one run; {cpu_model()}, {platform.python_version()}")
    print(table(rows))
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
