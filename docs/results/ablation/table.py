"""Prints the ablation table of README.md from eval runs' metrics.json: `python table.py LABEL=RUN_DIR ...` (LABEL may hold "=")."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _row(part: dict) -> list[str]:
    m = part["metrics"]
    s = m["string_stability"]["mean"]
    jerk = m["rms_jerk_mps3"]["mean"]
    hits = sum(m["collisions"]["mean"][i] * m["collisions"]["n"][i] for i in range(len(s)))
    return [f"{sum(s) / len(s):.3f}", f"{sum(s[1:]) / len(s[1:]):.3f}", " / ".join(f"{j:.2f}" for j in jerk),
            f"{hits:.0f} ({part['collided_episodes']}/{part['episodes']})"]


def main(pairs: list[str]) -> None:
    print("| variant | split | mean S_i CAV1–5 | mean S_i CAV2–5 | RMS jerk CAV1…CAV5, m/s³ | collisions (episodes) |")
    print("|---|---|---|---|---|---|")
    for pair in pairs:
        label, path = pair.rsplit("=", 1)
        metrics = json.loads((Path(path) / "metrics.json").read_text())
        for split in ("train", "test"):
            part = metrics["splits"].get(split)
            if part:
                print(f"| {label} | {split} | " + " | ".join(_row(part)) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
