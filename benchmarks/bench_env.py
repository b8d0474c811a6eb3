"""Vector-env throughput, numpy vs SUMO backend, E = 1 and 16, with the bare libsumo cost as the floor.

Usage: python benchmarks/bench_env.py [--steps 3000] [--envs 1 16] [--repeats 3] [--cavs 5 20]
                                     [--channel ideal cv2x]
Zero-action controller, ideal channel, 6 vehicles, 600-step NGSIM windows with automatic resets.
The last table is the cost per step by platoon size, N = 5 and N = 20 CAVs behind the leader (the
long-platoon regime, recipes/regimes/platoon-20.yaml), both backends at the first --envs value, with
the ratio to the first size measured in the same run; `--channel cv2x` measures it on that regime's
own radio too (C-V2X mode 4, 75 background vehicles/km, the Gilbert-Elliott layer), where the channel's
cost grows with the number of broadcasters.
env-steps/s counts every platoon (E per vector step), as DESIGN section 8 does. The floor rows drive
the same E x 6 vehicles of the same SUMO network through libsumo directly: simulationStep only (speeds
set once) and setSpeed of every vehicle + simulationStep, with the backend's resets left untimed.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from dct.core.recipe import load_recipe_dict, recipe_from_dict
from dct.data.leaders import resolve_profile
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.sim import sumo_backend

PROFILE = "i80_0400_veh2139"
WINDOW = 600


REGIME = Path(__file__).resolve().parents[1] / "recipes" / "regimes" / "platoon-20.yaml"


def make(backend: str, n_envs: int, n_cavs: int = 5, channel: str = "ideal"):
    data = {"name": "bench", "algo": {"name": "acc"}, "sim": {"backend": backend, "envs": n_envs},
            "leader": {"profiles": [PROFILE], "window_steps": WINDOW}, "platoon": {"n_vehicles": n_cavs + 1}}  # fmt: skip
    if channel == "cv2x":  # the long-platoon regime's radio and its background traffic, as that recipe has them
        regime = load_recipe_dict(REGIME)
        data["channel"] = regime["channel"]
        data["sim"]["background"] = regime["sim"]["background"]
        data["sim"]["road_length_m"] = regime["sim"]["road_length_m"]
    return recipe_from_dict(data)


def time_env(backend: str, n_envs: int, steps: int, repeats: int, n_cavs: int = 5, clock=time.perf_counter,
             channel: str = "ideal") -> float:  # fmt: skip
    """Best vector steps per second of VecPlatoonEnv.step with zero commands (per second of `clock`)."""
    recipe = make(backend, n_envs, n_cavs, channel)
    prof = resolve_profile(PROFILE, recipe.leader, recipe.platoon.dt_s)
    specs = [EpisodeSpec(prof, 0) for _ in range(n_envs)]
    env = VecPlatoonEnv(recipe, n_envs=n_envs, seed=0)
    zero = np.zeros((n_envs, recipe.n_agents))
    best = 0.0
    try:
        for _ in range(repeats):
            env.reset(specs)
            t0 = clock()
            for _ in range(steps):
                env.step(zero, next_specs=specs)
            best = max(best, steps / (clock() - t0))
    finally:
        env.close()
    return best


def time_floor(n_envs: int, steps: int, repeats: int) -> tuple[float, float, float]:
    """Best steps/s of (simulationStep only, setSpeed + simulationStep, SumoSimulator.step) on the same vehicles."""
    ls = sumo_backend.libsumo  # through the backend, the only module that imports libsumo
    recipe = make("sumo", n_envs)
    sim = sumo_backend.SumoSimulator(recipe, n_envs, 0)
    n = recipe.platoon.n_vehicles
    start = 20.0 + 14.0 * np.arange(n)[::-1] * np.ones((n_envs, 1))
    speed = np.full((n_envs, n), 1.5)  # slow enough that an episode never reaches the road's end
    ids = [vid for row in sim.ids for vid in row]
    mask = np.ones(n_envs, dtype=bool)
    rates = np.zeros(3)
    try:
        for _ in range(repeats):
            for which in range(3):
                done = 0
                elapsed = 0.0
                while done < steps:
                    sim.reset(mask, start, speed)
                    for vid in ids:
                        ls.vehicle.setSpeed(vid, 1.5)
                    chunk = min(WINDOW, steps - done)
                    t0 = time.perf_counter()
                    if which == 0:
                        for _ in range(chunk):
                            ls.simulationStep()
                    elif which == 1:
                        for _ in range(chunk):
                            for vid in ids:
                                ls.vehicle.setSpeed(vid, 1.5)
                            ls.simulationStep()
                    else:
                        for _ in range(chunk):
                            sim.step(speed)
                    elapsed += time.perf_counter() - t0
                    done += chunk
                rates[which] = max(rates[which], steps / elapsed)
    finally:
        sim.close()
    return tuple(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="vector steps per measurement")
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 16])
    parser.add_argument("--repeats", type=int, default=3, help="best of this many")
    parser.add_argument("--cavs", type=int, nargs="+", default=[5, 20], help="platoon sizes (CAVs) of the size table")
    parser.add_argument("--sizes-only", action="store_true", help="only the cost-per-step-by-size table")
    parser.add_argument("--channel", nargs="+", choices=("ideal", "cv2x"), default=["ideal"],
                        help="channels of the size table (cv2x: the platoon-20 regime's radio)")
    parser.add_argument("--backends", nargs="+", choices=("numpy", "sumo"), default=["numpy", "sumo"],
                        help="backends of the size table")
    args = parser.parse_args()
    if not args.sizes_only:
        backends_table(args)
    sizes_table(args)


def sizes_table(args) -> None:
    """CPU us per vector step at each platoon size, and its ratio to the first size, measured in this run
    (CPU time of this process, libsumo included: the ratio holds on a busy machine)."""
    n_envs = args.envs[0]
    header = (f"{'CAVs':>4}  {'backend':<8} {'channel':<8} {'E':>3} {'CPU us/vec step':>16} {'us/platoon step':>16} "
              f"{'x first size':>13}")  # fmt: skip
    print(header)
    print("-" * len(header))
    for channel in args.channel:
        for backend in args.backends:
            first = None
            for n_cavs in args.cavs:
                rate = time_env(backend, n_envs, args.steps, args.repeats, n_cavs, clock=time.process_time, channel=channel)
                us = 1e6 / rate
                first = first or us
                print(f"{n_cavs:>4}  {backend:<8} {channel:<8} {n_envs:>3} {us:>16.1f} {us / n_envs:>16.1f} "
                      f"{us / first:>12.2f}x")  # fmt: skip


def backends_table(args) -> None:
    header = f"{'E':>3}  {'what':<38} {'vec steps/s':>12} {'env-steps/s':>12} {'us/vec step':>12}"
    print(header)
    print("-" * len(header))
    summary = []
    for n_envs in args.envs:
        rows = {
            "env, numpy backend": time_env("numpy", n_envs, args.steps, args.repeats),
            "env, sumo backend": time_env("sumo", n_envs, args.steps, args.repeats),
        }
        floor = time_floor(n_envs, args.steps, args.repeats)
        rows["SumoSimulator.step alone"] = floor[2]
        rows["floor: libsumo setSpeed + simulationStep"] = floor[1]
        rows["floor: libsumo simulationStep only"] = floor[0]
        for what, rate in rows.items():
            print(f"{n_envs:>3}  {what:<38} {rate:>12,.0f} {rate * n_envs:>12,.0f} {1e6 / rate:>12.1f}")
        num, sumo = rows["env, numpy backend"], rows["env, sumo backend"]
        summary.append(
            f"E={n_envs}: numpy/sumo = {num / sumo:.2f}x; SUMO's share of a sumo env step: "
            f"libsumo floor {sumo / floor[1]:.0%} (setSpeed+step), backend {sumo / floor[2]:.0%}"
        )
    print()
    for line in summary:
        print(line)
    print()


if __name__ == "__main__":
    main()
