"""`make demo`: PATH CACC vs DWOC over a lossy channel, then dct's DCT-MARL trained on the quickstart vs PATH
CACC without leader coupling, then a shipped trained policy (`dct policies`) evaluated beside it."""

from __future__ import annotations

import sys
from pathlib import Path

from dct.cli.main import app

# the demo evaluates the first seed of the recommended DCT-MARL family (dct/data/policies/recommended.yaml);
# where none is recommended, the first paper DCT-MARL policy, else QUICKSTART_POLICY
QUICKSTART_POLICY = "quickstart-dct-marl-s0"
QUICKSTART_RECIPE = "recipes/quickstart-dct.yaml"  # the quickstart with dct's improvements
BASELINE_NAME = "quickstart-path-cacc-c1-0"  # PATH CACC c1 = 0 on QUICKSTART_RECIPE, the issue-15 yardstick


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


def demo_policy() -> str:
    """The shipped policy the demo evaluates: the recommended DCT-MARL family's first seed (what `dct eval
    --policy dct-marl` leads with), else the first paper-recipe DCT-MARL policy, else the quickstart one."""
    from dct.methods import is_proposed, proposed_method
    from dct.policies.catalog import recommended_policies, shipped_policies

    family = recommended_policies().get(proposed_method().name)
    if family:
        return family[0].name
    shipped = shipped_policies()
    paper = [p.name for p in shipped
             if is_proposed(p.meta["method"]) and str(p.meta.get("recipe", "")).startswith("paper")]
    return paper[0] if paper else QUICKSTART_POLICY


def _headline(run_id: str, runs_dir: Path) -> str:
    import orjson

    from dct.policies.export import headline

    metrics = orjson.loads((runs_dir / run_id / "metrics.json").read_bytes())
    test = (metrics.get("splits") or {}).get("test")
    parts = [_mean(headline(metrics), "training profiles"), *([_mean(headline(test), "test split")] if test else [])]
    return ", ".join(parts)


def _mean(h: dict, what: str) -> str:
    value = "-" if h["mean_string_stability"] is None else f"{h['mean_string_stability']:.3f}"
    return f"{value} on {what} ({h['episodes']} episodes, {h['collided_episodes']} collided)"


def shipped_beside(
    learned: str | None, runs_dir: Path, policy: str | None = None, baseline: str | None = None
) -> str:
    """Evaluate a shipped policy on its own recipe's training profiles, first eval seed (a short eval),
    and print its headline beside the `learned` (and `baseline`) eval run's; returns the shipped eval run's id."""
    from dct.policies.catalog import find_policy
    from dct.policies.load import policy_recipe

    shipped = find_policy(policy or demo_policy())
    seed = policy_recipe(shipped)[0].eval.seeds[0]
    _dct("eval", "--policy", shipped.name, "--set", f"eval.seeds=[{seed}]", "--set", "eval.splits=[]", "-q")
    ran = _latest(shipped.meta["recipe"], runs_dir)
    print("\nmean S_i over CAVs (lower is better):")
    if learned:
        print(f"  the quickstart DCT-MARL trained here ({learned}): {_headline(learned, runs_dir)}")
    if baseline:
        print(f"  PATH CACC c1 = 0 on the same recipe ({baseline}): {_headline(baseline, runs_dir)}")
    print(f"  shipped {shipped.name} ({shipped.meta['label']}, {shipped.meta['env_steps']:,} steps; {ran}): "
          f"{_headline(ran, runs_dir)}")
    full = shipped.meta.get("eval")
    if full:
        print(f"  {shipped.name}'s own full eval (meta.json, `dct eval --policy {shipped.name}` repeats it): "
              f"{_mean(full, 'training profiles')}" + (f", {_mean(full['test'], 'test split')}" if "test" in full else ""))
    return ran


def main() -> int:
    from dct.registry import default_runs_dir

    runs_dir = default_runs_dir()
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
    # the learning half: train dct's DCT-MARL on the quickstart (recipes/quickstart.yaml is the paper-faithful
    # variant), evaluate it, heatmap, compare with PATH CACC c1 = 0, the yardstick of docs/results/residual
    budget = []  # `python -m dct.cli.demo --train-steps N` shortens the training (a quick look at the flow)
    if "--train-steps" in sys.argv:
        budget = ["--max-steps", sys.argv[sys.argv.index("--train-steps") + 1]]
    from dct.core.recipe import load_recipe

    quickstart = load_recipe(QUICKSTART_RECIPE).name
    _dct("train", QUICKSTART_RECIPE, *budget)
    trained = _latest(quickstart, runs_dir, "train")
    _dct("eval", "--run", trained)
    learned = _latest(quickstart, runs_dir, "eval")
    _dct("eval", QUICKSTART_RECIPE, "--set", "algo=path-cacc", "--set", "algo.c1=0", "--set", f"name={BASELINE_NAME}")
    baseline = _latest(BASELINE_NAME, runs_dir, "eval")
    _dct("heatmap", learned)
    _dct("compare", learned, baseline, "--out", str(runs_dir / learned / "figures" / "compare"))
    _dct("runs")
    shipped = shipped_beside(learned, runs_dir, baseline=baseline)
    print(f"\noutputs under {runs_dir}/: {cacc}, {dwoc} (classical), {trained} (training), {learned}, "
          f"{baseline} and {shipped} (evaluations); each has log.mcap, metrics.json and figures/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
