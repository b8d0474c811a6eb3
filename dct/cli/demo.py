"""`make demo`: PATH CACC vs DWOC over a lossy channel, then DCT-MARL trained on the quickstart vs PATH CACC."""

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


def _latest(recipe_name: str, runs_dir: Path, kind: str = "eval") -> str:
    from dct.registry import list_runs

    return list_runs(runs_dir, kind=kind, recipe=recipe_name)[0]["id"]


def main() -> int:
    runs_dir = Path("runs")
    recipes = Path("recipes/demo")
    if not recipes.is_dir():
        print("run `make demo` from the repository root (recipes/demo not found)", file=sys.stderr)
        return 2
    _dct("recipe", "check", str(recipes / "path-cacc.yaml"))
    _dct("eval", str(recipes / "path-cacc.yaml"))
    _dct("eval", str(recipes / "dwoc.yaml"))
    cacc, dwoc = _latest("demo-path-cacc", runs_dir), _latest("demo-dwoc", runs_dir)
    _dct("heatmap", dwoc)
    out = runs_dir / dwoc / "figures" / "compare"
    _dct("compare", cacc, dwoc, "--out", str(out))
    if "--classical-only" in sys.argv:
        print(f"\noutputs: {runs_dir}/{cacc}/ and {runs_dir}/{dwoc}/ (log.mcap, metrics.json, figures/)")
        return 0
    # the learning half: train DCT-MARL on the quickstart recipe, evaluate it, heatmap, compare with PATH CACC
    budget = []  # `python -m dct.cli.demo --train-steps N` shortens the training (a quick look at the flow)
    if "--train-steps" in sys.argv:
        budget = ["--max-steps", sys.argv[sys.argv.index("--train-steps") + 1]]
    _dct("train", "recipes/quickstart.yaml", *budget)
    trained = _latest("quickstart", runs_dir, "train")
    _dct("eval", "--run", trained)
    learned = _latest("quickstart", runs_dir, "eval")
    _dct("eval", "recipes/quickstart.yaml", "--set", "algo.name=path-cacc", "--set", "name=quickstart-path-cacc")
    baseline = _latest("quickstart-path-cacc", runs_dir, "eval")
    _dct("heatmap", learned)
    _dct("compare", learned, baseline, "--out", str(runs_dir / learned / "figures" / "compare"))
    _dct("runs")
    print(f"\noutputs under {runs_dir}/: {cacc}, {dwoc} (classical), {trained} (training), {learned} and "
          f"{baseline} (evaluations); each has log.mcap, metrics.json and figures/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
