"""Prints the residual-policy tables from eval runs' metrics.json.

    python table.py LABEL=EVAL_RUN_DIR[+STRESS_RUN_DIR] ...
    python table.py --per-cav LABEL=EVAL_RUN_DIR[+STRESS_RUN_DIR] ...

    python table.py --stress-profiles LABEL=EVAL_RUN_DIR+STRESS_RUN_DIR ...

--per-cav prints instead each CAV's RMS jerk, mean over seeds, per split, and its ratio to the same CAV of
the first label (issue 15's target is every CAV <= 1.2x the tuned controller's). --stress-profiles prints
the same per stress leader, with S_i CAV2-5, to show which leader a variant's stress figures come from.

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


def _jerks(part: dict) -> list[float]:
    return part["metrics"]["rms_jerk_mps3"]["mean"]


def per_cav(pairs: list[str]) -> None:
    """Each label's per-CAV RMS jerk (mean over its seeds) per split, and the ratio to the first label's."""
    jerks: dict[str, dict[str, list[list[float]]]] = {}
    for pair in pairs:
        label, eval_dir, stress_dir = _parse(pair)
        metrics, out = _load(eval_dir), jerks.setdefault(label, {})
        for split in ("train", "test"):
            if part := _part(metrics, split):
                out.setdefault(split, []).append(_jerks(part))
        if stress_dir:
            out.setdefault("stress", []).append(_jerks(_load(stress_dir)))
    mean = {label: {split: [sum(c) / len(c) for c in zip(*seeds, strict=True)] for split, seeds in by.items()}
            for label, by in jerks.items()}  # fmt: skip
    ref = next(iter(mean.values()))
    print("| variant | split | seeds | RMS jerk CAV1…CAV5, m/s³ | ratio to the first row's, CAV1…CAV5 | worst ratio |")
    print("|---|---|---|---|---|---|")
    for label, by in mean.items():
        for split in SPLITS:
            if split not in by:
                continue
            ratios = [a / b for a, b in zip(by[split], ref[split], strict=True)] if split in ref else []
            cells = " / ".join(f"{j:.2f}" for j in by[split])
            shown = " / ".join(f"{r:.2f}" for r in ratios) if ratios else "–"
            worst = f"{max(ratios):.2f}" if ratios else "–"
            print(f"| {label} | {split} | {len(jerks[label][split])} | {cells} | {shown} | {worst} |")


def stress_profiles(pairs: list[str]) -> None:
    """Per stress leader and label: S_i CAV2-5 and each CAV's RMS jerk (means over seeds and episodes), and
    the jerk's ratio to the first label's on the same leader."""
    by: dict[str, dict[str, list[dict]]] = {}  # profile -> label -> episode metrics
    for pair in pairs:
        label, _, stress_dir = _parse(pair)
        for ep in _load(stress_dir)["per_episode"]:
            by.setdefault(ep["profile"], {}).setdefault(label, []).append(ep["metrics"])
    print("| stress leader | variant | episodes | S_i CAV2–5 | RMS jerk CAV1…CAV5, m/s³ | ratio to the first row's | worst ratio |")
    print("|---|---|---|---|---|---|---|")
    for profile, labels in by.items():
        ref = None
        for label, eps in labels.items():
            s_i = sum(sum(m["string_stability"][1:]) / len(m["string_stability"][1:]) for m in eps) / len(eps)
            jerk = [sum(c) / len(eps) for c in zip(*(m["rms_jerk_mps3"] for m in eps), strict=True)]
            ref = ref or jerk
            ratios = [a / b for a, b in zip(jerk, ref, strict=True)]
            print(f"| {profile} | {label} | {len(eps)} | {s_i:.3f} | " + " / ".join(f"{j:.2f}" for j in jerk)
                  + " | " + " / ".join(f"{r:.2f}" for r in ratios) + f" | {max(ratios):.2f} |")


def _parse(pair: str) -> tuple[str, str, str]:
    """LABEL=EVAL_RUN_DIR[+STRESS_RUN_DIR] -> (label, eval dir, stress dir or '')."""
    label, paths = pair.rsplit("=", 1)
    eval_dir, _, stress_dir = paths.partition("+")
    return label, eval_dir, stress_dir


def _load(path: str) -> dict:
    return json.loads((Path(path) / "metrics.json").read_text())


def main(pairs: list[str]) -> None:
    variants: dict[str, list[dict[str, tuple]]] = {}
    for pair in pairs:
        label, eval_dir, stress_dir = _parse(pair)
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
    if sys.argv[1:2] == ["--per-cav"]:
        per_cav(sys.argv[2:])
    elif sys.argv[1:2] == ["--stress-profiles"]:
        stress_profiles(sys.argv[2:])
    else:
        main(sys.argv[1:])
