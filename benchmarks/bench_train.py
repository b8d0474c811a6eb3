"""Training throughput (env steps/s) with and without per-step MCAP logging, E = 1 and E = 16; projected
wall time of 1,000,000 steps; evaluation decision latency per step of the trained policy vs the paper's 6 ms.

    python benchmarks/bench_train.py [--algo dct-marl] [--steps 3000] [--backend numpy] [--channel abstract]
    python benchmarks/bench_train.py --logging-share [--recipe R] [--steps 3000]   # MCAP + checkpoints, % of wall
    python benchmarks/bench_train.py --to-quality [--recipe R] [--eval-every 50000] [--set KEY=VALUE ...]
    python benchmarks/bench_train.py --to-quality --from-run RUN [--probe train] [--write] [--runs-dir D]

--to-quality trains the recipe (default recipes/paper/dct-marl.yaml) and, every --eval-every env steps,
pauses the clock to evaluate the current policy on a fixed small eval set (the recipe's first
--eval-profiles profiles, seed 0, deterministic actions); it stops at mean S_i <= --bar (0.11) and
reports the training wall time and env steps to get there, with the curve (S_i vs training wall time)
as a PNG and JSON under docs/results/time-to-quality/.

--to-quality --from-run RUN trains nothing: it reads the checkpoint evals that
`dct eval --run RUN --checkpoint all` made and reports the first checkpoint whose --probe set (default
`train`: the recipe's eval profiles x eval seeds) has mean S_i (over every CAV) <= --bar and no
collision, with its env steps and the training wall time the run recorded at that checkpoint: as
recorded, i.e. under whatever load the machine had while it trained. JSON + PNG only with --write.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from dct.agents.threads import set_torch_threads
from dct.controllers.factory import load_policy_controller
from dct.core.recipe import load_recipe, recipe_from_dict
from dct.loops.evaluate import evaluate
from dct.loops.train import train

sys.path.insert(0, str(Path(__file__).parent))
from update_fixture import PAPER_RECIPE  # noqa: E402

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


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} / {five:.1f} (1 / 5 min, {os.cpu_count()} cores)"


class _CountingRecorder:
    """McapRecorder whose write_step / write / attach / close add their CPU time to `SPENT` (by class)."""

    SPENT: dict[str, float] = {}

    @classmethod
    def make(cls, base):
        spent = cls.SPENT

        def timed(name):
            method = getattr(base, name)

            def run(self, *args, **kwargs):
                t0 = time.thread_time()
                try:
                    return method(self, *args, **kwargs)
                finally:
                    key = "checkpoints" if name == "attach" else "log"
                    spent[key] = spent.get(key, 0.0) + time.thread_time() - t0

            return run

        return type("Timed" + base.__name__, (base,), {n: timed(n) for n in ("write_step", "write", "attach", "close")})


def logging_share(args) -> None:
    """Share of the training loop's CPU time spent writing MCAP and checkpoints (the loop runs in one thread)."""
    import dct.loops.train as train_module

    sets = [*(args.set or []), "sim.backend=numpy", "channel.model=abstract", "sim.background.per_km=0"]
    recipe = load_recipe(args.recipe, sets)
    envs, warm = recipe.sim.envs, recipe.train.batch_size * 2
    every = max(recipe.sim.envs, args.steps // 3)  # a few checkpoints in the measured stretch
    recipe = recipe.model_copy(update={
        "train": recipe.train.model_copy(update={"warmup_steps": warm, "total_steps": warm + args.steps}),
        "record": recipe.record.model_copy(update={"every_step": True, "checkpoint_every_steps": every}),
    })
    base, serialise = train_module.McapRecorder, train_module.checkpoint_bytes
    spent = _CountingRecorder.SPENT

    def timed_checkpoint(*a, **kw):
        t0 = time.thread_time()
        try:
            return serialise(*a, **kw)
        finally:
            spent["checkpoints"] = spent.get("checkpoints", 0.0) + time.thread_time() - t0

    train_module.McapRecorder, train_module.checkpoint_bytes = _CountingRecorder.make(base), timed_checkpoint
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.thread_time()
            train(recipe, Path(tmp))
            total = time.thread_time() - t0
    finally:
        train_module.McapRecorder, train_module.checkpoint_bytes = base, serialise
    log, ckpt = spent.get("log", 0.0), spent.get("checkpoints", 0.0)
    print(f"logging share of training: {recipe.algo.name}, E = {envs}, {warm + args.steps} env steps "
          f"({warm} warm-up), every step logged, a checkpoint every {every} steps; thread CPU time; {_load()}")
    print(f"  training loop        {total:8.2f} s")
    print(f"  MCAP (steps, updates, episodes, close) {log:6.2f} s   {100 * log / total:5.2f} %   (target <= 5 %)")
    print(f"  checkpoints (serialise + attach) {ckpt:6.2f} s   {100 * ckpt / total:5.2f} %")


def _mean_string_stability(episodes: list[dict]) -> float:
    values = [v for ep in episodes for v in ep["metrics"]["string_stability"] if v is not None]
    crashed = any(ep["collisions"] for ep in episodes)
    return float("inf") if crashed or not values else float(np.mean(values))


class _EpisodeSink:
    """A recorder that keeps only the /train/episode summaries (the quality probe logs nothing)."""

    def __init__(self):
        self.episodes: list[dict] = []

    def write(self, topic, msg, log_time_ns):
        if topic == "/train/episode":
            self.episodes.append(msg)

    def write_step(self, arrays, log_time_ns):
        pass

    def close(self):
        pass


def probe_quality(learner, eval_recipe, step: int) -> float:
    """Mean S_i of the learner's current deterministic policy over the eval set (a copy: training is untouched)."""
    from dct.agents.learner import make_learner
    from dct.agents.policy import PolicyController
    from dct.loops.evaluate import run_episodes

    copy = make_learner(eval_recipe, len(eval_recipe.eval.profiles) * len(eval_recipe.eval.seeds))
    copy.load_state_dict(learner.state_dict())
    sink = _EpisodeSink()
    run_episodes(eval_recipe, PolicyController(copy, step), sink)
    return _mean_string_stability(sink.episodes)


def to_quality(args) -> None:
    import dct.agents.learner as learner_module

    recipe = load_recipe(args.recipe, args.set)
    # the probe runs on the numpy twin (bit-exact with SUMO): a second SUMO in this process would close
    # the training's (libsumo runs one simulation at a time)
    eval_recipe = recipe.model_copy(update={
        "eval": recipe.eval.model_copy(update={"profiles": recipe.eval.profiles[: args.eval_profiles], "seeds": [0]}),
        "sim": recipe.sim.model_copy(update={"backend": "numpy"})})
    captured, curve, state = {}, [], {"steps": 0, "next": args.eval_every, "paused": 0.0}
    make = learner_module.make_learner

    def capture(r, n_envs):
        # catches train()'s learner, then steps aside: the probes' own copies are made by the original
        # (when they came through here too, they replaced it and every later probe re-read the first copy)
        learner_module.make_learner = make
        captured["learner"] = make(r, n_envs)
        return captured["learner"]

    t_start = time.perf_counter()

    def progress(n, info=""):
        state["steps"] += n
        if state["steps"] < state["next"] or "learner" not in captured:
            return
        state["next"] += args.eval_every
        t_pause = time.perf_counter()
        train_wall = t_pause - t_start - state["paused"]
        s_i = probe_quality(captured["learner"], eval_recipe, state["steps"])
        state["paused"] += time.perf_counter() - t_pause
        ok = bool(np.isfinite(s_i))
        curve.append({"env_steps": state["steps"], "train_wall_s": round(train_wall, 2),
                      "mean_S_i": s_i if ok else None, "collision": not ok})
        shown = f"{s_i:.4f}" if np.isfinite(s_i) else "- (a collision in the probe)"
        print(f"  {state['steps']:>9,} env steps  {train_wall:8.1f} s  mean S_i {shown}", flush=True)
        if ok and s_i <= args.bar:
            signal.raise_signal(signal.SIGINT)  # train() finishes its log and stops

    learner_module.make_learner = capture
    print(f"time to quality: {args.recipe.name} {' '.join(args.set or [])}, bar mean S_i <= {args.bar} on "
          f"{len(eval_recipe.eval.profiles)} profile(s) x seed 0, a probe every {args.eval_every:,} env steps; "
          f"{torch.get_num_threads()} torch thread(s); {_load()}", flush=True)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            train(recipe, Path(tmp), progress=progress)
    finally:
        learner_module.make_learner = make
    scored = [c for c in curve if c["mean_S_i"] is not None]
    reached = next((c for c in scored if c["mean_S_i"] <= args.bar), None)
    if reached:
        print(f"reached mean S_i {reached['mean_S_i']:.4f} <= {args.bar} after {reached['env_steps']:,} env steps, "
              f"{reached['train_wall_s']:.1f} s of training wall time (probes excluded); {_load()}")
    else:
        last = curve[-1]["env_steps"] if curve else 0  # the run may have been stopped (Ctrl-C) before its end
        print(f"not reached by {last:,} env steps, the last probe (of {recipe.train.total_steps:,}; best "
              f"{min((c['mean_S_i'] for c in scored), default=float('nan')):.4f}, {len(curve) - len(scored)} of {len(curve)} probes had a collision); {_load()}")
    _write(args.out, args.name or recipe.name, {"recipe": str(args.recipe), "set": args.set or [], "bar": args.bar,
                                                "reached": reached, "curve": curve, "load": os.getloadavg()},
           args.bar, "training wall time, min (quality probes excluded)")


def from_run(args) -> None:
    """Time to quality read off an existing run's checkpoint evals (nothing is trained or evaluated)."""
    from dct.analysis.checkpoint_curve import curve_rows, first_at_quality
    from dct.loops.checkpoint_evals import require_training_run
    from dct.registry import default_runs_dir, find_run

    root = args.runs_dir or default_runs_dir()
    run = require_training_run(find_run(root, args.from_run))
    rows = curve_rows(root, run)
    curve = [{"env_steps": r["env_steps"], "train_wall_s": r["wall_s"], "wall_from": r["wall_from"],
              "mean_S_i": s["mean_s_i"] if not s["collisions"] else None, "collision": bool(s["collisions"]),
              "eval_run": r["eval_runs"].get("eval")}
             for r in rows if (s := r["sets"].get(args.probe))]
    print(f"time to quality of {run.id} from its checkpoint evals: bar mean S_i (every CAV) <= {args.bar} without a "
          f"collision on the {args.probe} set; {len(curve)} of {len(rows)} checkpoint(s) evaluated")
    if not curve:
        print(f"  nothing to read: run `dct eval --run {run.id} --checkpoint all` first")
    for c in curve:
        shown = "- (a collision)" if c["collision"] else f"{c['mean_S_i']:.4f}" if c["mean_S_i"] is not None else "-"
        wall = "?" if c["train_wall_s"] is None else f"{c['train_wall_s']:8.1f} s"
        print(f"  {c['env_steps']:>9,} env steps  {wall}  mean S_i {shown}")
    row = first_at_quality(rows, args.bar, args.probe)
    how = {"meta": "the training wall time the run recorded with the checkpoint",
           "clock": "when the checkpoint was written minus the run's start (a resumed run's pauses included)"}
    reached = None
    if row is not None:
        reached = next(c for c in curve if c["env_steps"] == row["env_steps"])
        wall = "an unknown wall time" if row["wall_s"] is None else f"{row['wall_s']:.1f} s ({row['wall_s'] / 60:.1f} min)"
        before = [c["env_steps"] for c in curve if c["env_steps"] < row["env_steps"]]
        since = f"after the {before[-1]:,}-step one" if before else "at the first evaluated checkpoint"
        print(f"reached mean S_i {reached['mean_S_i']:.4f} <= {args.bar} at the {row['env_steps']:,}-step checkpoint, "
              f"{wall} of training: {how.get(row['wall_from'], 'not recorded')}, as recorded, i.e. under whatever "
              f"load the machine had while the run trained (an upper bound: the bar was crossed {since})")
    elif curve:
        print(f"not reached by any evaluated checkpoint (last: {curve[-1]['env_steps']:,} env steps)")
    if args.write:
        _write(args.out, args.name or f"{run.info.get('recipe', 'run')}-s{run.info.get('seed', 0)}-{run.id[-6:]}",
               {"run": run.id, "probe": args.probe, "bar": args.bar, "reached": reached, "curve": curve,
                "wall_time": "as recorded by the run (under whatever load it trained)"},
               args.bar, "training wall time, min (as recorded)")


def _write(out: Path, name: str, payload: dict, bar: float, xlabel: str) -> None:
    """The result's JSON and its S_i-vs-wall-time PNG under `out`."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(payload, indent=1))
    _plot(payload["curve"], bar, out / f"{name}.png", f"{name}: mean S_i vs training wall time", xlabel)
    print(f"curve: {out / (name + '.png')}")


def _plot(curve: list[dict], bar: float, path: Path, title: str, xlabel: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    finite = [c for c in curve if c["mean_S_i"] is not None and c["train_wall_s"] is not None]
    ax.plot([c["train_wall_s"] / 60 for c in finite], [c["mean_S_i"] for c in finite], "o-")
    ax.axhline(bar, color="k", ls="--", lw=0.8, label=f"bar {bar}")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("mean S_i (eval set)")
    ax.set_title(title, fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="dct-marl")
    ap.add_argument("--steps", type=int, default=3000, help="env steps after warm-up per measurement")
    ap.add_argument("--backend", default="numpy")
    ap.add_argument("--channel", default="abstract")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--logging-share", action="store_true", help="MCAP and checkpoint share of training time")
    ap.add_argument("--to-quality", action="store_true", help="train until the eval set's mean S_i <= --bar")
    ap.add_argument("--recipe", type=Path, default=PAPER_RECIPE)
    ap.add_argument("--set", action="append", help="recipe override KEY=VALUE (repeatable)")
    ap.add_argument("--eval-every", type=int, default=50_000, help="env steps between quality probes")
    ap.add_argument("--eval-profiles", type=int, default=2, help="eval profiles of the probe (seed 0 each)")
    ap.add_argument("--bar", type=float, default=0.11, help="mean S_i that counts as the paper's quality")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "results" / "time-to-quality")
    ap.add_argument("--name", help="file name of the curve (default: the recipe's name; with --from-run recipe-seed-id)")
    ap.add_argument("--from-run", metavar="RUN", help="with --to-quality: read it off this training run's checkpoint "
                    "evals (`dct eval --run RUN --checkpoint all`) instead of training")
    ap.add_argument("--runs-dir", type=Path, help="registry of --from-run (default $DCT_RUNS_DIR, else ./runs)")
    ap.add_argument("--probe", default="train", choices=("train", "test", "stress"),
                    help="with --from-run: the set whose mean S_i must reach --bar (train: the recipe's eval profiles)")
    ap.add_argument("--write", action="store_true", help="with --from-run: also write the JSON and PNG under --out")
    args = ap.parse_args()
    if args.from_run and not args.to_quality:
        ap.error("--from-run goes with --to-quality")
    set_torch_threads(args.threads)
    if args.to_quality and args.from_run:
        return from_run(args)
    if args.to_quality:
        return to_quality(args)
    if args.logging_share:
        return logging_share(args)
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
