"""Prints the residual-policy tables from eval runs' metrics.json.

    python table.py LABEL=EVAL_RUN_DIR[+STRESS_RUN_DIR] ...

A label given several times is several seeds of one variant: each seed's row, then their mean (the mean over
seeds of the per-seed means over episodes). Splits: the recipe's eval profiles (training profiles), the test
split, and the stress leaders (a separate eval run over the stress leader names).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

SPLITS = ("train", "test", "stress")


def _part(metrics: dict, split: str) -> dict | None:
    return (metrics.get("splits") or {}).get(split)


def _numbers(part: dict) -> tuple[float, float, int, int]:
    """(mean S_i CAV2-5, worst-CAV RMS jerk, collision episodes, episodes) of one split of one eval run."""
    m = part["metrics"]
    s = m["string_stability"]["mean"]
    return sum(s[1:]) / len(s[1:]), max(m["rms_jerk_mps3"]["mean"]), part["collided_episodes"], part["episodes"]


def _load(path: str) -> dict:
    return json.loads((Path(path) / "metrics.json").read_text())


def main(pairs: list[str]) -> None:
    variants: dict[str, list[dict[str, tuple]]] = {}
    for pair in pairs:
        label, paths = pair.rsplit("=", 1)
        eval_dir, _, stress_dir = paths.partition("+")
        metrics = _load(eval_dir)
        seed_row = {split: _numbers(p) for split in ("train", "test") if (p := _part(metrics, split))}
        if stress_dir:
            stress = _load(stress_dir)
            seed_row["stress"] = _numbers(stress)  # an eval run over the stress leaders alone
        seed_row["_seed"] = json.loads((Path(eval_dir) / "run.json").read_text()).get("seed")
        variants.setdefault(label, []).append(seed_row)
    head = " | ".join(f"S_i CAV2–5 {s} | worst jerk {s} | coll. {s}" for s in SPLITS)
    print(f"| variant | seed | {head} |")
    print("|---|---|" + "---|" * (3 * len(SPLITS)))
    for label, seeds in variants.items():
        rows = [(str(r["_seed"]), r) for r in seeds]
        if len(seeds) > 1:
            mean = {}
            for split in SPLITS:
                got = [r[split] for r in seeds if split in r]
                if len(got) == len(seeds):
                    mean[split] = (sum(g[0] for g in got) / len(got), sum(g[1] for g in got) / len(got),
                                   sum(g[2] for g in got), sum(g[3] for g in got))
            rows.append((f"mean of {len(seeds)}", mean))
        for seed, r in rows:
            cells = []
            for split in SPLITS:
                if split in r:
                    s, j, c, n = r[split]
                    cells += [f"{s:.3f}", f"{j:.2f}", f"{c}/{n}"]
                else:
                    cells += ["–", "–", "–"]
            name = f"**{label}**" if seed.startswith("mean") else label
            print(f"| {name} | {seed} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
