"""`make demo`: evaluate PATH CACC and DWOC on NGSIM leaders over a lossy channel, heatmap, compare."""

from __future__ import annotations

import sys
from pathlib import Path

from dct.cli.main import app


def _dct(*args: str) -> None:
    print(f"\n$ dct {' '.join(args)}", flush=True)
    try:
        app(list(args), standalone_mode=False)
    except SystemExit as exc:  # typer.Exit inside standalone_mode=False surfaces as an exit code
        if exc.code:
            raise
    return None


def _latest_eval(recipe_name: str, runs_dir: Path) -> str:
    from dct.registry import list_runs

    rows = list_runs(runs_dir, kind="eval", recipe=recipe_name)
    return rows[0]["id"]


def main() -> int:
    runs_dir = Path("runs")
    recipes = Path("recipes/demo")
    if not recipes.is_dir():
        print("run `make demo` from the repository root (recipes/demo not found)", file=sys.stderr)
        return 2
    _dct("recipe", "check", str(recipes / "path-cacc.yaml"))
    _dct("eval", str(recipes / "path-cacc.yaml"))
    _dct("eval", str(recipes / "dwoc.yaml"))
    cacc, dwoc = _latest_eval("demo-path-cacc", runs_dir), _latest_eval("demo-dwoc", runs_dir)
    _dct("heatmap", dwoc)
    out = runs_dir / dwoc / "figures" / "compare"
    _dct("compare", cacc, dwoc, "--out", str(out))
    _dct("runs")
    print(f"\noutputs: {runs_dir}/{cacc}/ and {runs_dir}/{dwoc}/ (log.mcap, metrics.json, figures/)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
