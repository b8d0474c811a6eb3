"""Training episodes per 5k-step bin of train runs: share that collided, mean length, median return
(`python collapse.py LABEL=RUN_DIR ...`)."""

from __future__ import annotations

import sys

import numpy as np

from dct.record.reader import read_run_logs

BIN = 5000


def main(pairs: list[str]) -> None:
    for pair in pairs:
        label, path = pair.rsplit("=", 1)
        episodes = read_run_logs(path).topic("/train/episode")
        cells = []
        for lo in range(0, max(e["env_steps"] for e in episodes) + 1, BIN):
            part = [e for e in episodes if lo <= e["env_steps"] < lo + BIN]
            if part:
                hit = np.mean([e["terminated"] for e in part])
                ret = np.median([np.mean(e["returns"]) for e in part])
                length = np.mean([e["length_steps"] for e in part])
                cells.append(f"{lo // 1000}-{(lo + BIN) // 1000}k: {hit:.0%} crashed, {length:.0f} steps, "
                             f"median return {ret:.3g} (n={len(part)})")
        print(f"{label}: " + "; ".join(cells) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
