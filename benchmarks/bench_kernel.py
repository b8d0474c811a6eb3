"""The env step under sim.kernel numba against the numpy reference, as ratios measured in this process.

Usage: python benchmarks/bench_kernel.py [--steps 1200] [--repeats 5]

Each case drives VecPlatoonEnv on the numpy backend with zero commands over 600-step NGSIM windows with
automatic resets, once per kernel per repetition, interleaved (numpy, numba, numpy, ...) so that machine
noise hits both alike. Figures are medians of process CPU time (time spent descheduled on a loaded machine
does not count), with the load average beside them. Rows: the whole env.step, and inside it the safety
layer with the lag model, the simulator step, the channel's transmit, the mailbox's post and read, and the
observation's own state and radar; the rest of env.step is the tracking errors, the reward and the step
record (one compiled call under numba) and the step's own Python. The numba functions are compiled (or loaded
from numba's cache) before timing; the first-call compile time is printed on its own.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_eval import timed  # noqa: E402  (benchmarks/ is not a package)
from summary import add_row  # noqa: E402

from dct.core.recipe import recipe_from_dict  # noqa: E402
from dct.data.leaders import resolve_profile  # noqa: E402
from dct.loops.env import EpisodeSpec, VecPlatoonEnv  # noqa: E402

PROFILE = "i80_0400_veh2139"
LOSSY = {"model": "abstract", "max_age_ms": 500, "abstract": {
    "loss": {"kind": "gilbert-elliott", "p_good_to_bad": 0.05, "p_bad_to_good": 0.3, "loss_bad": 1.0},
    "delay": {"kind": "uniform", "low_ms": 10, "high_ms": 150}}}
CASES = {  # name: (channel section, background veh/km, E)
    "C-V2X, 75 veh/km, E = 1": ({"model": "cv2x"}, 75.0, 1),
    "C-V2X, 75 veh/km, E = 16": ({"model": "cv2x"}, 75.0, 16),
    "quickstart channel (lossy, delayed), E = 8": (LOSSY, 0.0, 8),
}


def recipe(kernel: str, channel: dict, per_km: float, n_envs: int):
    return recipe_from_dict({
        "name": "bench", "algo": {"name": "acc"}, "channel": channel,
        "sim": {"backend": "numpy", "envs": n_envs, "kernel": kernel, "background": {"per_km": per_km}},
        "leader": {"profiles": [PROFILE], "window_steps": 600},
    })


def parts():
    from dct.channel.mailbox import Mailbox, NumbaMailbox
    from dct.sim.numpy_backend import NumpySimulator

    return [
        (VecPlatoonEnv, "step", "env.step"),
        (VecPlatoonEnv, "_dynamics", "  safety layer + lag model"),
        (VecPlatoonEnv, "_dynamics_numba", "  safety layer + lag model"),  # its compiled twin: the same row
        (NumpySimulator, "step", "  simulator step (positions, collisions)"),
        (VecPlatoonEnv, "_transmit", "  channel transmit"),
        (Mailbox, "post_read", "  mailbox post + read"),
        (NumbaMailbox, "post_read", "  mailbox post + read"),
        (VecPlatoonEnv, "_observe", "  observation (own state, radar)"),
    ]


def run_case(kernel: str, channel: dict, per_km: float, n_envs: int, steps: int) -> dict[str, float]:
    """CPU s of each part over `steps` vector steps."""
    r = recipe(kernel, channel, per_km, n_envs)
    prof = resolve_profile(PROFILE, r.leader, r.platoon.dt_s)
    specs = [EpisodeSpec(prof, 0, seed=e) for e in range(n_envs)]
    env = VecPlatoonEnv(r, seed=0)
    zero = np.zeros((n_envs, r.n_agents))
    env.reset(specs)
    spent: dict[str, float] = {}
    with timed(spent, parts()):
        for _ in range(steps):
            env.step(zero, next_specs=specs)
    env.close()
    return spent


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} / {five:.1f} (1 / 5 min, {os.cpu_count()} cores)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1200, help="vector steps per measurement")
    ap.add_argument("--repeats", type=int, default=5, help="median of this many, interleaved")
    ap.add_argument("--summary", type=Path, help="append the headline ratios to this file (run_all.py)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    run_case("numba", {"model": "cv2x"}, 75.0, 1, 2)  # compiles, or loads numba's on-disk cache
    print(f"numba first call (compile or cache load): {time.perf_counter() - t0:.2f} s wall")
    labels = list(dict.fromkeys(label for _, _, label in parts()))
    for name, (channel, per_km, n_envs) in CASES.items():
        runs: dict[str, list[dict[str, float]]] = {"numpy": [], "numba": []}
        for _ in range(args.repeats):
            for kernel in runs:
                runs[kernel].append(run_case(kernel, channel, per_km, n_envs, args.steps))
        print(f"\n{name}: CPU us per vector step, median of {args.repeats} x {args.steps} steps; {_load()}")
        print(f"  {'':36s} {'numpy':>8} {'numba':>8} {'numpy / numba':>14}")
        for label in labels:
            ref = statistics.median(r.get(label, 0.0) for r in runs["numpy"]) / args.steps * 1e6
            fast = statistics.median(r.get(label, 0.0) for r in runs["numba"]) / args.steps * 1e6
            print(f"  {label:36s} {ref:8.0f} {fast:8.0f} {ref / fast:13.2f}x")
            if label == "env.step":
                add_row(args.summary, f"compiled vs numpy env step, {name} (bench_kernel.py)", ref / fast, ">= 3",
                        ref / fast >= 3, f"{ref:.0f} vs {fast:.0f} us CPU per vector step, median of {args.repeats}")


if __name__ == "__main__":
    main()
