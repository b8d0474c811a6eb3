"""Channel cost per step (ms) at E = 1 and E = 16: 6 platoon vehicles plus the cv2x background.

Usage: python benchmarks/bench_channel.py [--background-per-km X] [--steps 600] [--repeats 5]
Prints one line per (model, E): the best-of-repeats mean ms per transmit() call, and for the
mailbox the cost of post() + read().
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dct.channel.factory import make_channel
from dct.channel.mailbox import Mailbox
from dct.channel.report import cruise_positions_m
from dct.core.recipe import BackgroundConfig, ChannelConfig

CALIBRATED_BACKGROUND_PER_KM = 75.0  # 150 veh/km on two lanes: a dense, physical highway
SPACING_M = 13.5  # 2 m + 1.0 s x 7 m/s gap + 4.5 m length


def time_channel(cfg: ChannelConfig, n_envs: int, steps: int, repeats: int, traffic=None) -> float:
    """Best mean ms per transmit() over `repeats` episodes of `steps` steps (first step, setup, excluded)."""
    pos = cruise_positions_m(SPACING_M * np.arange(6), steps + 1, n_envs, 7.0, 0.1)
    best = np.inf
    for rep in range(repeats):
        ch = make_channel(cfg, 0.1, traffic)
        ch.reset(n_envs, 6, np.random.default_rng(rep))
        ch.transmit(0, pos[0])
        t0 = time.process_time()
        for t in range(1, steps + 1):
            ch.transmit(t, pos[t])
        best = min(best, (time.process_time() - t0) / steps)
    return best * 1e3


def time_mailbox(cfg: ChannelConfig, n_envs: int, steps: int, repeats: int) -> float:
    """Best mean ms per post() + read() on the outcomes of `cfg`'s channel."""
    pos = cruise_positions_m(SPACING_M * np.arange(6), steps, n_envs, 7.0, 0.1)
    ch = make_channel(cfg, 0.1)
    ch.reset(n_envs, 6, np.random.default_rng(0))
    txs = [ch.transmit(t, pos[t]) for t in range(steps)]
    samples = np.zeros((n_envs, 6, 4))
    best = np.inf
    for _ in range(repeats):
        box = Mailbox(n_envs, 6, 4, 0.1, cfg.max_age_ms)
        t0 = time.process_time()
        for t in range(steps):
            box.post(t, samples, txs[t])
            box.read(t)
        best = min(best, (time.process_time() - t0) / steps)
    return best * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--background-per-km", type=float, default=CALIBRATED_BACKGROUND_PER_KM)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    traffic = BackgroundConfig(per_km=args.background_per_km)
    cv2x = ChannelConfig(model="cv2x")
    configs = {
        "ideal": ChannelConfig(model="ideal"),
        "abstract": ChannelConfig(model="abstract"),
        f"cv2x bg={args.background_per_km:g}/km/lane": cv2x,
        "cv2x + GE impair": ChannelConfig(
            model="cv2x", impair={"loss": {"kind": "gilbert-elliott"}},
        ),
    }
    print(f"channel cost per step, best of {args.repeats} x {args.steps} steps, 6 platoon vehicles")
    for n_envs in (1, 16):
        for name, cfg in configs.items():
            ms = time_channel(cfg, n_envs, args.steps, args.repeats, traffic)
            print(f"  E={n_envs:<3d} {name:<28s} {ms:8.3f} ms/step  ({ms / n_envs * 1e3:7.1f} us per env-step)")
        ms = time_mailbox(cv2x, n_envs, args.steps, args.repeats)
        print(f"  E={n_envs:<3d} {'mailbox post+read':<28s} {ms:8.3f} ms/step  ({ms / n_envs * 1e3:7.1f} us per env-step)")


if __name__ == "__main__":
    main()
