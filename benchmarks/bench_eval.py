"""Wall time of one 600-step, 6-vehicle evaluation episode with MCAP logging, with logging plus the 3D
scene (record.scene) and without logging (ratios = overheads).

    python benchmarks/bench_eval.py [--algo path-cacc] [--channel abstract] [--backend numpy] [--repeats 5]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from dct.controllers.factory import make_controller
from dct.evaluate import run_episodes
from dct.recipe import recipe_from_dict
from dct.record.scene import ScenePainter
from dct.record.writer import McapRecorder, NullRecorder

PAPER_S = 3.7  # the paper's 600-step simulation on a quad-core i5 (sec. VI)


def one_episode(recipe, log_dir: Path | None, scene: bool = False) -> float:
    controller = make_controller(recipe)
    painter = ScenePainter(length_m=recipe.platoon.length_m) if scene else None
    recorder = McapRecorder(log_dir / "log.mcap", {"bench": "1"}, scene=painter) if log_dir else NullRecorder()
    t0 = time.perf_counter()
    run_episodes(recipe, controller, recorder)
    recorder.close()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="path-cacc")
    ap.add_argument("--channel", default="abstract")
    ap.add_argument("--backend", default="numpy")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    recipe = recipe_from_dict({
        "name": "bench", "algo": {"name": args.algo}, "channel": {"model": args.channel},
        "sim": {"backend": args.backend}, "eval": {"profiles": ["i80_0400_veh2139"], "seeds": [0]},
    })
    with tempfile.TemporaryDirectory() as tmp:
        logged, scened, bare = [], [], []
        for k in range(args.repeats):  # interleaved so machine noise hits all alike
            d, ds = Path(tmp) / f"r{k}", Path(tmp) / f"s{k}"
            d.mkdir()
            ds.mkdir()
            logged.append(one_episode(recipe, d))
            scened.append(one_episode(recipe, ds, scene=True))
            bare.append(one_episode(recipe, None))
    best_log, best_scene, best_bare = min(logged), min(scened), min(bare)
    print(f"600-step episode, {args.algo}, {args.channel} channel, {args.backend} backend (best of {args.repeats})")
    print(f"  with MCAP logging    {best_log:7.3f} s   ({best_log / 600 * 1e3:.2f} ms/step)")
    print(f"  without logging      {best_bare:7.3f} s   ({best_bare / 600 * 1e3:.2f} ms/step)")
    print(f"  with logging + scene {best_scene:7.3f} s   ({best_scene / 600 * 1e3:.2f} ms/step)")
    print(f"  logging overhead     {best_log / best_bare:7.3f} x   (budget <= 1.10)")
    print(f"  scene overhead       {best_scene / best_log:7.3f} x   (on the logged eval; record.scene default on if <= 1.05)")
    print(f"  vs paper's {PAPER_S} s   {PAPER_S / best_log:7.1f} x faster")


if __name__ == "__main__":
    main()
