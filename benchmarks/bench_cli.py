"""How fast the command line answers: `dct --help` and `dct runs` against a bare interpreter and against
`import typer, rich, pydantic` (what any typer CLI pays), all measured in the same run.

Usage: python benchmarks/bench_cli.py [--repeats 9] [--json]
Each command runs as a fresh process, the four taking turns so that a change of load hits them alike;
the median wall time of each is reported, with the ratios the targets are stated in (dct --help and
dct runs each at most 3x the typer/rich/pydantic import and at most 0.8 s on an idle machine) and the
load average before and after. Bytecode is cached in a temporary folder (as an installed package has it),
and every command runs once unmeasured first.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from summary import add_row  # noqa: E402  (benchmarks/ is not a package)

ROOT = Path(__file__).resolve().parents[1]
RATIO_TARGET = 3.0  # x the typer/rich/pydantic import
IDLE_TARGET_S = 0.8


def commands(runs_dir: Path) -> dict[str, tuple[list[str], dict[str, str]]]:
    py = sys.executable
    return {
        "python -c pass": ([py, "-c", "pass"], {}),
        "import typer, rich, pydantic": ([py, "-c", "import typer, rich, pydantic"], {}),
        "dct --help": ([py, "-m", "dct", "--help"], {}),
        "dct runs (empty registry)": ([py, "-m", "dct", "runs"], {"DCT_RUNS_DIR": str(runs_dir)}),
    }


def wall_s(argv: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(argv, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    elapsed = time.perf_counter() - t0
    if done.returncode:
        raise SystemExit(f"{' '.join(argv)} failed ({done.returncode}): {done.stderr.decode()[-500:]}")
    return elapsed


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return f"{line.split(':', 1)[1].strip()}, {os.cpu_count()} cores"
    except OSError:
        pass
    return f"{os.cpu_count()} cores"


def measure(repeats: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="dct-bench-cli-") as tmp:
        runs_dir = Path(tmp) / "runs"
        base = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        base["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        base["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
        cmds = commands(runs_dir)
        load_before = os.getloadavg()
        for argv, extra in cmds.values():  # writes the bytecode cache; not measured
            wall_s(argv, {**base, **extra})
        times: dict[str, list[float]] = {name: [] for name in cmds}
        for _ in range(repeats):
            for name, (argv, extra) in cmds.items():
                times[name].append(wall_s(argv, {**base, **extra}))
        load_after = os.getloadavg()
    median = {name: statistics.median(ts) for name, ts in times.items()}
    floor = median["import typer, rich, pydantic"]
    return {
        "machine": cpu_model(),
        "python": sys.version.split()[0],
        "repeats": repeats,
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in load_after],
        "median_s": {k: round(v, 4) for k, v in median.items()},
        "min_s": {k: round(min(v), 4) for k, v in times.items()},
        "ratio_to_typer_rich_pydantic": {k: round(v / floor, 2) for k, v in median.items()},
        "ratio_to_python_pass": {k: round(v / median["python -c pass"], 1) for k, v in median.items()},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--summary", type=Path, help="append the headline ratios to this file (run_all.py)")
    args = ap.parse_args()
    res = measure(max(1, args.repeats))
    med = res["median_s"]
    add_row(args.summary, "dct --help vs python -c pass (bench_cli.py)", res["ratio_to_python_pass"]["dct --help"], "",
            None, f"{med['dct --help']:.3f} vs {med['python -c pass']:.3f} s wall, median of {res['repeats']}")
    ratio = res["ratio_to_typer_rich_pydantic"]["dct --help"]
    add_row(args.summary, "dct --help vs import typer, rich, pydantic (bench_cli.py)", ratio, "<= 3", ratio <= RATIO_TARGET,
            f"{med['dct --help']:.3f} vs {med['import typer, rich, pydantic']:.3f} s wall, median of {res['repeats']}")
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"{res['machine']}; python {res['python']}; median of {res['repeats']} runs each, taking turns")
    print(f"load average (1, 5, 15 min): {res['load_average_before']} before, {res['load_average_after']} after")
    print(f"{'command':<30} {'median s':>9} {'min s':>7} {'x typer/rich/pydantic':>22} {'x python -c pass':>17}")
    for name, s in res["median_s"].items():
        print(f"{name:<30} {s:>9.3f} {res['min_s'][name]:>7.3f} "
              f"{res['ratio_to_typer_rich_pydantic'][name]:>22.2f} {res['ratio_to_python_pass'][name]:>17.1f}")
    for name in ("dct --help", "dct runs (empty registry)"):
        ratio, s = res["ratio_to_typer_rich_pydantic"][name], res["median_s"][name]
        print(f"{name}: {ratio:.2f}x the typer/rich/pydantic import (target <= {RATIO_TARGET:g}x: "
              f"{'met' if ratio <= RATIO_TARGET else 'missed'}), {s:.2f} s (target <= {IDLE_TARGET_S} s idle: "
              f"{'met' if s <= IDLE_TARGET_S else 'missed'}{'' if res['load_average_before'][0] < 0.5 else '; the machine is not idle'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
