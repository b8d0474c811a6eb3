"""Training throughput (env steps/s) with and without per-step MCAP logging, E = 1 and E = 16; projected
wall time of 1,000,000 steps; evaluation decision latency per step of the trained policy vs the paper's 6 ms.

    python benchmarks/bench_train.py [--algo dct-marl] [--steps 3000] [--backend numpy] [--channel abstract]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch

from dct.controllers.factory import load_policy_controller
from dct.evaluate import evaluate
from dct.recipe import recipe_from_dict
from dct.train import train

PAPER_DECISION_MS = 6.0


def recipe(algo: str, envs: int, every_step: bool, backend: str, channel: str, warmup: int, total: int):
    return recipe_from_dict({
        "name": "bench-train", "algo": {"name": algo},
        "sim": {"backend": backend, "envs": envs}, "channel": {"model": channel},
        "leader": {"source": "ngsim", "profiles": ["i80_0400_veh2139", "i80_0400_veh368"]},
        "train": {"total_steps": total, "warmup_steps": warmup, "batch_size": 256},
        "record": {"every_step": every_step, "checkpoint_every_steps": 10**9},
        "eval": {"profiles": ["i80_0400_veh2139"], "seeds": [0]},
    })


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="dct-marl")
    ap.add_argument("--steps", type=int, default=3000, help="env steps after warm-up per measurement")
    ap.add_argument("--backend", default="numpy")
    ap.add_argument("--channel", default="abstract")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"{args.algo}, {args.backend} backend, {args.channel} channel, update-to-data 1 update per vector step, "
          f"batch 256, torch threads {args.threads}")
    print(f"{'E':>3} {'logging':>8} {'env steps/s':>12} {'1M steps':>10}")
    with tempfile.TemporaryDirectory() as tmp:
        last_run = None
        for envs in (1, 16):
            warmup = 256 * envs  # the buffer must hold a batch before updates start
            rates = {}
            for every_step in (True, False):
                r = recipe(args.algo, envs, every_step, args.backend, args.channel, warmup, warmup + args.steps)
                # the random-action warm-up is excluded: time a warm-up-only run and subtract it
                t0 = time.perf_counter()
                train(r, Path(tmp), max_steps=warmup)
                t_warm = time.perf_counter() - t0
                t0 = time.perf_counter()
                run = train(r, Path(tmp))
                wall = time.perf_counter() - t0 - t_warm
                rates[every_step] = args.steps / wall
                last_run = (run, r)
                print(f"{envs:>3} {'on' if every_step else 'off':>8} {rates[every_step]:>12,.0f} "
                      f"{1e6 / rates[every_step] / 60:>8.1f} min")
            print(f"    logging cost at E={envs}: {rates[False] / rates[True]:.3f} x")
        run, r = last_run
        ev = evaluate(r, Path(tmp), load_policy_controller(run, r))
        timing = json.loads((ev.dir / "timing.json").read_text())
        print(f"decision latency (act for 5 agents, E=1): mean {timing['act_mean_ms']:.2f} ms, "
              f"p95 {timing['act_p95_ms']:.2f} ms  (paper: ~{PAPER_DECISION_MS} ms)")
        print(f"600-step eval episode with logging: {timing['eval_wall_s']:.3f} s (paper: 3.7 s)")


if __name__ == "__main__":
    main()
