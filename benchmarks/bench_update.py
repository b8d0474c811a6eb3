"""One learner update (batch 256, one torch thread) in ms and as ratios, all measured in this process:
to a CleanRL-style single-agent SAC update of the same sizes (sac_anchor.py), and to the matmul floor
(every matmul the updates run, forward and backward, replayed alone with the same shapes).

Repetitions are interleaved (update, anchor, floor, update, ...) and each figure is a median, so the
load of a shared machine hits all three alike; the load average is printed with the figures.

    python benchmarks/bench_update.py [--algo dct-marl] [--repeats 30] [--recipe recipes/paper/dct-marl.yaml]
        [--set train.smooth_weight=0.05 ...]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile

from dct.agents.threads import set_torch_threads

sys.path.insert(0, str(Path(__file__).parent))
from sac_anchor import SacAnchor  # noqa: E402
from update_fixture import PAPER_RECIPE, bench_recipe, filled_learner  # noqa: E402

MATMULS = {"aten::mm", "aten::bmm", "aten::baddbmm", "aten::addmm", "aten::addmv", "aten::addmv_", "aten::mv"}


def matmul_shapes(fn, calls: int) -> list[tuple[str, list]]:
    """The (op, input shapes) of every matmul kernel `calls` runs of fn execute."""
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for _ in range(calls):
            fn()
    return [(e.name, e.input_shapes) for e in prof.events() if e.name in MATMULS]


def replay(shapes: list[tuple[str, list]]):
    """A function that runs the same matmuls on fresh contiguous operands (no elementwise work)."""
    calls = []
    for name, s in shapes:
        if name in ("aten::mm", "aten::bmm", "aten::mv"):
            args = [torch.randn(s[0]), torch.randn(s[1])]
        else:  # addmm, baddbmm, addmv(_): bias, a, b
            args = [torch.randn(s[0]), torch.randn(s[1]), torch.randn(s[2])]
        op = {"aten::mm": torch.mm, "aten::bmm": torch.bmm, "aten::mv": torch.mv, "aten::addmm": torch.addmm,
              "aten::baddbmm": torch.baddbmm}.get(name, torch.addmv)
        calls.append((op, args))

    def run() -> None:
        for op, args in calls:
            op(*args)

    return run


def timed(fn) -> float:
    """CPU seconds of this thread (one torch thread runs inline): time spent descheduled on a loaded
    machine does not count, the cache contention it causes still does."""
    t0 = time.thread_time()
    fn()
    return time.thread_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="dct-marl")
    ap.add_argument("--recipe", type=Path, default=PAPER_RECIPE)
    ap.add_argument("--repeats", type=int, default=30, help="interleaved rounds (each: one cycle of updates)")
    ap.add_argument("--reference", action="store_true",
                    help="also time tests/reference_update.py (the update before the performance work)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                    help="a recipe override, as dct train's --set (repeatable)")
    args = ap.parse_args()
    set_torch_threads(1)
    torch.manual_seed(0)
    recipe = bench_recipe(args.recipe, args.algo, args.overrides)
    learner = filled_learner(recipe)
    f = learner.features
    # one cycle holds the prior-net step once (it runs every prior_every_updates updates)
    cycle = getattr(recipe.algo, "prior_every_updates", 1) if learner.prior is not None else 1

    def updates() -> None:
        for _ in range(cycle):
            learner.update()

    anchor = SacAnchor(f.critic_dim, recipe.algo.hidden, recipe.train.batch_size)
    for _ in range(3):
        updates()
        anchor.update()
    shapes = matmul_shapes(updates, 1)
    floor, n_mm = replay(shapes), len(shapes) / cycle
    reference = None
    if args.reference:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from tests import reference_update

        def reference() -> None:
            for _ in range(cycle):
                reference_update.update(learner)

    t_upd, t_anchor, t_floor, t_ref = [], [], [], []
    for _ in range(args.repeats):
        t_upd.append(timed(updates) / cycle)
        t_anchor.append(timed(anchor.update))
        t_floor.append(timed(floor) / cycle)
        if reference:
            t_ref.append(timed(reference) / cycle)
    upd, anc, flo = (statistics.median(t) * 1e3 for t in (t_upd, t_anchor, t_floor))
    load = os.getloadavg()
    print(f"{args.algo} update, batch {recipe.train.batch_size}, {recipe.n_agents} agents, hidden {recipe.algo.hidden}, "
          f"1 torch thread, CPU ms (thread time), median of {args.repeats} interleaved rounds of {cycle} update(s); "
          f"load average {load[0]:.1f} / {load[1]:.1f} (1 / 5 min, {os.cpu_count()} cores)")
    print(f"  update                          {upd:7.2f} ms")
    print(f"  CleanRL-style SAC, 1 agent      {anc:7.2f} ms   update / anchor {upd / anc:5.2f} x, "
          f"per agent {upd / (recipe.n_agents * anc):5.2f} x")
    if t_ref:
        ref = statistics.median(t_ref) * 1e3
        print(f"  reference (pre-optimisation)    {ref:7.2f} ms   reference / update {ref / upd:5.2f} x, "
              f"reference / floor {ref / flo:5.2f} x")
    print(f"  matmul floor ({n_mm:.0f} matmuls)     {flo:7.2f} ms   update / floor  {upd / flo:5.2f} x   (target <= 2)")


if __name__ == "__main__":
    main()
