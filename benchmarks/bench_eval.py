"""Evaluation cost, as ratios measured in this process: a 600-step, 6-vehicle PATH CACC episode with MCAP
logging, with logging plus the 3D scene, and without logging; act() of a DCT-MARL policy for one
platoon; and the budgeted case, a trained policy on SUMO + C-V2X (75 background veh/km), E = 1, one
episode, every step logged (target <= 0.19 s), with its breakdown.

Repetitions are interleaved (logged, scene, bare, logged, ...), figures are medians of process CPU
time (time spent descheduled on a loaded machine does not count; the fsync at close does not either),
and the load average is printed with them.

    python benchmarks/bench_eval.py [--algo path-cacc] [--repeats 7] [--run RUN_ID] [--runs-dir DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from dct.agents.threads import set_torch_threads
from dct.controllers.factory import make_controller
from dct.evaluate import run_episodes
from dct.recipe import load_recipe, recipe_from_dict
from dct.record.scene import ScenePainter
from dct.record.writer import McapRecorder, NullRecorder

PAPER_S = 3.7  # the paper's 600-step simulation on a quad-core i5 (sec. VI)
BUDGET_S = PAPER_S / 20
QUICKSTART = Path(__file__).resolve().parents[1] / "recipes" / "quickstart.yaml"
BUDGETED = ["sim.backend=sumo", "channel.model=cv2x", "sim.background.per_km=75", "eval.profiles=[i80_0400_veh2139]",
            "eval.seeds=[0]", "eval.splits=[]"]  # one episode: the quickstart also evaluates the test split


class _Timed:
    """Wraps a controller or recorder and adds the CPU time of the named methods to `spent`."""

    def __init__(self, inner, spent: dict[str, float], names: tuple[str, ...]):
        self._inner, self._spent, self._names = inner, spent, names

    def __getattr__(self, name):
        attr = getattr(self._inner, name)
        if name not in self._names:
            return attr

        def timed(*args, **kwargs):
            t0 = time.process_time()
            try:
                return attr(*args, **kwargs)
            finally:
                self._spent[name] = self._spent.get(name, 0.0) + time.process_time() - t0
                self._spent["calls:" + name] = self._spent.get("calls:" + name, 0) + 1

        return timed


def one_episode(recipe, controller, log_dir: Path | None, scene: bool = False, spent: dict | None = None):
    """(CPU s, wall s) of run_episodes with a recorder (or none) and closing it."""
    painter = ScenePainter(length_m=recipe.platoon.length_m) if scene else None
    recorder = McapRecorder(log_dir / "log.mcap", {"bench": "1"}, scene=painter) if log_dir else NullRecorder()
    if spent is not None:
        controller = _Timed(controller, spent, ("act",))
        recorder = _Timed(recorder, spent, ("write_step", "write", "close"))
    t0, w0 = time.process_time(), time.perf_counter()
    run_episodes(recipe, controller, recorder)
    recorder.close()
    return time.process_time() - t0, time.perf_counter() - w0


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} / {five:.1f} (1 / 5 min, {os.cpu_count()} cores)"


def classical(args, tmp: Path) -> None:
    recipe = recipe_from_dict({
        "name": "bench", "algo": {"name": args.algo}, "channel": {"model": args.channel},
        "sim": {"backend": args.backend}, "eval": {"profiles": ["i80_0400_veh2139"], "seeds": [0]},
    })
    logged, scened, bare = [], [], []
    for k in range(args.repeats):  # interleaved so machine noise hits all alike
        d, ds = tmp / f"r{k}", tmp / f"s{k}"
        d.mkdir()
        ds.mkdir()
        logged.append(one_episode(recipe, make_controller(recipe), d)[0])
        scened.append(one_episode(recipe, make_controller(recipe), ds, scene=True)[0])
        bare.append(one_episode(recipe, make_controller(recipe), None)[0])
    log, scene, no = (statistics.median(v) for v in (logged, scened, bare))
    print(f"600-step episode, {args.algo}, {args.channel} channel, {args.backend} backend, CPU s, median of "
          f"{args.repeats}; {_load()}")
    print(f"  with MCAP logging    {log:7.3f} s   ({log / 600 * 1e3:.3f} ms/step)")
    print(f"  without logging      {no:7.3f} s   ({no / 600 * 1e3:.3f} ms/step)")
    print(f"  with logging + scene {scene:7.3f} s   ({scene / 600 * 1e3:.3f} ms/step)")
    print(f"  logging overhead     {log / no:7.3f} x   (budget <= 1.10; {(log - no) / 600 * 1e6:.0f} us/step)")
    print(f"  scene overhead       {scene / log:7.3f} x   (on the logged eval)")


def policy_controller(args, recipe):
    """The trained policy of --run, or an untrained learner of the recipe (act() costs the same)."""
    from dct.agents.learner import make_learner
    from dct.agents.policy import PolicyController
    from dct.controllers.factory import load_policy_controller
    from dct.registry import find_run

    if args.run:
        return load_policy_controller(find_run(args.runs_dir, args.run), recipe), f"run {args.run}"
    return PolicyController(make_learner(recipe, 1), 0), "untrained (no --run)"


def budgeted(args, tmp: Path) -> None:
    recipe = load_recipe(QUICKSTART, BUDGETED)
    controller, source = policy_controller(args, recipe)
    runs = []
    for k in range(args.budget_repeats):
        spent: dict[str, float] = {}
        d = tmp / f"b{k}"
        d.mkdir()
        cpu, wall = one_episode(recipe, controller, d, spent=spent)
        runs.append((cpu, wall, spent))
    cpu, wall, spent = sorted(runs, key=lambda r: r[0])[len(runs) // 2]
    act, logging = spent.get("act", 0.0), sum(spent.get(n, 0.0) for n in ("write_step", "write", "close"))
    steps = int(spent.get("calls:act", 0))
    print(f"budgeted case: DCT-MARL policy ({source}), SUMO + C-V2X, 75 background veh/km, E = 1, one episode, "
          f"every step logged; median of {args.budget_repeats}; {steps} steps; {_load()}")
    print(f"  episode              {cpu:7.3f} s CPU, {wall:.3f} s wall   (target <= {BUDGET_S:.3f} s; "
          f"paper {PAPER_S} s: {PAPER_S / cpu:.1f}x faster)")
    print(f"  act()                {act:7.3f} s   ({act / steps * 1e3:.3f} ms per decision of 5 agents)")
    print(f"  logging              {logging:7.3f} s   ({logging / steps * 1e6:.0f} us/step)")
    print(f"  env (SUMO, C-V2X, features, the rest) {cpu - act - logging:7.3f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="path-cacc")
    ap.add_argument("--channel", default="abstract")
    ap.add_argument("--backend", default="numpy")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--run", help="a trained quickstart run (dct train recipes/quickstart.yaml) for the budgeted case")
    ap.add_argument("--runs-dir", type=Path, default=Path(os.environ.get("DCT_RUNS_DIR", "runs")))
    ap.add_argument("--budget-repeats", type=int, default=3)
    ap.add_argument("--skip-budgeted", action="store_true", help="only the classical episode")
    args = ap.parse_args()
    set_torch_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        classical(args, Path(tmp))
        if not args.skip_budgeted:
            budgeted(args, Path(tmp))


if __name__ == "__main__":
    main()
