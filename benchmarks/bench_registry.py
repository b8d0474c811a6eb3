"""`dct runs` at scale: list and filter a registry of N fabricated eval runs, reported as a ratio against
20 runs (listing should grow at most linearly, and 2,000 runs list in <= 1 s).

    python benchmarks/bench_registry.py [--runs 2000] [--repeat 5]

Each fabricated run is a copy of one real 10-step eval run's folder (run.json with its own id, the
recipes, metrics.json, log.mcap); a tenth are train runs of another method so the filters have work."""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from dct.registry import list_runs


def one_real_run(root: Path) -> Path:
    from typer.testing import CliRunner

    from dct.cli.main import app

    res = CliRunner().invoke(app, ["eval", "recipes/demo/path-cacc.yaml", "--set", "leader.window_steps=10",
                                   "--set", "eval.seeds=[0]", "--set", "eval.profiles=[i80_0400_veh2139]",
                                   "--set", "eval.splits=[]", "-q", "--runs-dir", str(root)])  # fmt: skip
    assert res.exit_code == 0, res.output
    (run_dir,) = root.iterdir()
    return run_dir


def fabricate(template: Path, runs_dir: Path, n: int) -> None:
    info = json.loads((template / "run.json").read_text())
    runs_dir.mkdir(parents=True)
    for i in range(n):
        run_id = f"20260101-{i // 3600:02d}{i // 60 % 60:02d}{i % 60:02d}-bench-s0-{i:06x}"
        folder = runs_dir / run_id
        folder.mkdir()
        for name in ("recipe.yaml", "resolved.yaml", "metrics.json", "log.mcap"):
            shutil.copyfile(template / name, folder / name)
        method = "dwoc" if i % 10 == 0 else info.get("method", "path-cacc")
        (folder / "run.json").write_text(json.dumps({**info, "id": run_id, "method": method,
                                                     "created": f"2026-01-01T00:00:{i % 60:02d}.000Z"}))


def timed(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        template = one_real_run(Path(tmp) / "template")
        small, large = Path(tmp) / "small", Path(tmp) / "large"
        fabricate(template, small, 20)
        fabricate(template, large, args.runs)
        out = {}
        for label, fn in (("list", lambda d: list_runs(d)), ("filter method", lambda d: list_runs(d, method="dwoc"))):
            t_small = timed(lambda fn=fn: fn(small), args.repeat)
            t_large = timed(lambda fn=fn: fn(large), args.repeat)
            out[label] = (t_small, t_large)
            ratio = t_large / t_small
            print(f"{label:14s} 20 runs {t_small * 1e3:7.1f} ms   {args.runs} runs {t_large * 1e3:7.1f} ms   "
                  f"ratio {ratio:5.1f} (linear: {args.runs / 20:.0f})  {'ok' if t_large <= 1.0 else 'OVER 1 s'}")


if __name__ == "__main__":
    main()
