"""Evaluation cost, as ratios measured in this process: a 600-step, 6-vehicle PATH CACC episode with MCAP
logging, with logging plus the 3D scene, and without logging; the same logging ratio at E = 42 (the
quickstart's test split, 42 platoons in one batch; target <= 1.10); act() of a DCT-MARL policy for one
platoon, torch against numpy (numpy_policy.py); and the budgeted case, a trained policy on SUMO + C-V2X
(75 background veh/km), E = 1, one episode, every step logged (target <= 0.19 s), with a per-step table
of its parts and the floor that no policy or logging change can go below (the same episode with a
zero-cost controller and no logging), and the budgeted episode again under sim.kernel numpy (the default
is numba where it imports).

Repetitions are interleaved (logged, scene, bare, logged, ...; at E = 42, pairs that take turns which
goes first, after an untimed pair), figures are medians of process CPU time (time spent descheduled on
a loaded machine does not count; the fsync at close does not either), printed with their spread and
the load average.

    python benchmarks/bench_eval.py [--algo path-cacc] [--repeats 7] [--e42-repeats 9] [--policy NAME | --run RUN_ID]
    python benchmarks/bench_eval.py --only-budgeted [--budget-repeats 3]   # the budgeted case alone
    python benchmarks/bench_eval.py --skip-e1 --skip-budgeted               # logging at E = 42 alone

The budgeted case's policy is the shipped `quickstart-dct-marl-s0` (the paper-faithful quickstart recipe
at 100k steps) unless --run names a trained quickstart run or --policy another shipped policy.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from summary import add_row  # noqa: E402  (benchmarks/ is not a package)

from dct.agents.threads import set_torch_threads  # noqa: E402
from dct.channel.kernel import resolve_kernel  # noqa: E402
from dct.controllers.factory import make_controller  # noqa: E402
from dct.core.recipe import load_recipe, recipe_from_dict  # noqa: E402
from dct.loops.evaluate import run_episodes  # noqa: E402
from dct.record.scene import ScenePainter  # noqa: E402
from dct.record.writer import McapRecorder, NullRecorder  # noqa: E402

PAPER_S = 3.7  # the paper's 600-step simulation on a quad-core i5 (sec. VI)
BUDGET_S = PAPER_S / 20
QUICKSTART = Path(__file__).resolve().parents[1] / "recipes" / "quickstart.yaml"
BUDGETED = ["sim.backend=sumo", "channel.model=cv2x", "sim.background.per_km=75", "eval.profiles=[i80_0400_veh2139]",
            "eval.seeds=[0]", "eval.splits=[]"]  # one episode: the quickstart also evaluates the test split


@contextlib.contextmanager
def timed(spent: dict[str, float], targets: list[tuple[object, str, str]]):
    """Adds the CPU time of each (owner, attribute, label) callable to spent[label] while inside; the
    attributes are patched on their class or module and restored on exit."""
    saved = []
    for owner, name, label in targets:
        inner = getattr(owner, name)

        def wrapper(*args, _inner=inner, _label=label, **kwargs):
            t0 = time.process_time()
            try:
                return _inner(*args, **kwargs)
            finally:
                spent[_label] = spent.get(_label, 0.0) + time.process_time() - t0

        saved.append((owner, name, owner.__dict__[name] if name in vars(owner) else inner))
        setattr(owner, name, wrapper)
    try:
        yield spent
    finally:
        for owner, name, original in reversed(saved):
            setattr(owner, name, original)


def budget_parts(kernel: str) -> list[tuple[object, str, str]]:
    """What the budgeted episode's table splits out under sim.kernel `kernel`; indentation = nested in
    the row above. Under numba the env calls compiled kernels in place of the numpy functions (the
    mailbox's post and read are one compiled call, the safety filter runs inside the compiled
    dynamics step), so the rows time those calls: no row stands for a function the kernel skips."""
    import libsumo

    from dct.agents.numpy_policy import NumpyPolicy
    from dct.channel.cv2x import Cv2xChannel
    from dct.channel.mailbox import Mailbox, NumbaMailbox
    from dct.loops.env import VecPlatoonEnv
    from dct.platoon.features import FeatureBuilder
    from dct.sim.sumo_backend import SumoSimulator

    if kernel == "numba":
        from dct.agents.numba_policy import CompiledFeatures
        from dct.platoon import numba_kernels

        features = [(CompiledFeatures, "__call__", "  features (eq. 17)")]  # the numpy act's default then
        mailbox = [(NumbaMailbox, "post_read", "  mailbox post + read (one compiled call)")]
        dynamics = [(numba_kernels, "dynamics_step", "  safety layer + lag model (one compiled call)")]
    else:
        features = [(FeatureBuilder, "__call__", "  features (eq. 17)")]
        mailbox = [(Mailbox, "post_read", "  mailbox post + read"), (Mailbox, "post", "    mailbox post")]
        dynamics = [(VecPlatoonEnv, "_apply_safety", "  safety layer")]
    return [
        (NumpyPolicy, "__call__", "act() (numpy policy)"),
        *features,
        (VecPlatoonEnv, "step", "env.step"),
        (SumoSimulator, "step", "  SUMO (setSpeed, step, positions)"),
        (libsumo, "simulationStep", "    libsumo.simulationStep"),
        (Cv2xChannel, "transmit", "  C-V2X channel"),
        *mailbox,
        (VecPlatoonEnv, "_observe", "  observation (own state, radar)"),
        *dynamics,
        (McapRecorder, "write_step", "MCAP write_step (encode, write)"),
        (McapRecorder, "close", "MCAP close"),
    ]


def one_episode(recipe, controller, log_dir: Path | None, scene: bool = False):
    """(CPU s, wall s) of run_episodes with a recorder (or none) and closing it."""
    painter = ScenePainter(length_m=recipe.platoon.length_m) if scene else None
    recorder = McapRecorder(log_dir / "log.mcap", {"bench": "1"}, scene=painter) if log_dir else NullRecorder()
    t0, w0 = time.process_time(), time.perf_counter()
    run_episodes(recipe, controller, recorder)
    recorder.close()
    return time.process_time() - t0, time.perf_counter() - w0


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} / {five:.1f} (1 / 5 min, {os.cpu_count()} cores)"


def _fresh(tmp: Path, name: str) -> Path:
    d = tmp / name
    d.mkdir()
    return d


def classical(args, tmp: Path) -> None:
    recipe = recipe_from_dict({
        "name": "bench", "algo": {"name": args.algo}, "channel": {"model": args.channel},
        "sim": {"backend": args.backend}, "eval": {"profiles": ["i80_0400_veh2139"], "seeds": [0]},
    })
    logged, scened, bare = [], [], []
    for k in range(args.repeats):  # interleaved so machine noise hits all alike
        logged.append(one_episode(recipe, make_controller(recipe), _fresh(tmp, f"r{k}"))[0])
        scened.append(one_episode(recipe, make_controller(recipe), _fresh(tmp, f"s{k}"), scene=True)[0])
        bare.append(one_episode(recipe, make_controller(recipe), None)[0])
    log, scene, no = (statistics.median(v) for v in (logged, scened, bare))
    print(f"600-step episode, {args.algo}, {args.channel} channel, {args.backend} backend, CPU s, median of "
          f"{args.repeats}; {_load()}")
    print(f"  with MCAP logging    {log:7.3f} s   ({log / 600 * 1e3:.3f} ms/step)")
    print(f"  without logging      {no:7.3f} s   ({no / 600 * 1e3:.3f} ms/step)")
    print(f"  with logging + scene {scene:7.3f} s   ({scene / 600 * 1e3:.3f} ms/step)")
    print(f"  logging overhead     {log / no:7.3f} x   (budget <= 1.10; {(log - no) / 600 * 1e6:.0f} us/step)")
    print(f"  scene overhead       {scene / log:7.3f} x   (on the logged eval)")


def spread(values: list[float]) -> str:
    """min / quartiles / max of a few figures, as the bench prints a spread."""
    q1, q2, q3 = statistics.quantiles(values, n=4, method="inclusive") if len(values) > 1 else values * 3
    return f"min {min(values):.3f}, quartiles {q1:.3f} / {q2:.3f} / {q3:.3f}, max {max(values):.3f}"


def logging_at_e42(args, tmp: Path) -> None:
    """Logging on vs off when 42 platoons run at once: the quickstart's test split (its 42 NGSIM leaders, one
    batch), a classical controller, every step of every platoon logged. One untimed pair first (numba's
    cache, imports), then `--e42-repeats` pairs taking turns which goes first (ABBA), a garbage collection
    before each episode; the ratio is of the medians, and the pairs' own ratios give its spread."""
    recipe = load_recipe(QUICKSTART, [f"algo.name={args.algo}", "eval.profiles=[]", "eval.splits=[test]",
                                      "eval.seeds=[0]"])

    def logged_episode(k: int) -> float:
        gc.collect()
        return one_episode(recipe, make_controller(recipe), _fresh(tmp, f"e42-{k}"))[0]

    def bare_episode() -> float:
        gc.collect()
        return one_episode(recipe, make_controller(recipe), None)[0]

    logged_episode(-1), bare_episode()  # warm-up, not timed
    logged, bare = [], []
    for k in range(args.e42_repeats):
        if k % 2:
            bare.append(bare_episode())
            logged.append(logged_episode(k))
        else:
            logged.append(logged_episode(k))
            bare.append(bare_episode())
    log, no = statistics.median(logged), statistics.median(bare)
    pairs = [a / b for a, b in zip(logged, bare, strict=True)]
    print(f"E = 42 (the quickstart's test split in one batch), {args.algo}, {recipe.channel.model} channel, "
          f"sim.kernel {resolve_kernel(recipe.sim.kernel)}, CPU s, median of {args.e42_repeats} pairs taking turns; "
          f"{_load()}")
    print(f"  with MCAP logging    {log:7.3f} s   ({spread(logged)})")
    print(f"  without logging      {no:7.3f} s   ({spread(bare)})")
    verdict = "met" if log / no <= 1.10 else "missed"
    print(f"  logging overhead     {log / no:7.3f} x   (target <= 1.10: {verdict}; "
          f"{(log - no) * 1e3:.0f} ms per episode; the pairs' own ratios: {spread(pairs)})")
    add_row(args.summary, "logging on vs off, E = 42 (bench_eval.py)", log / no, "<= 1.10", log / no <= 1.10,
            f"{log:.3f} vs {no:.3f} s CPU, median of {args.e42_repeats} pairs; pairs {min(pairs):.3f}-{max(pairs):.3f}x")


def policy_controllers(args, recipe):
    """(numpy, torch) controllers of the trained policy of --run, else of the shipped policy --policy,
    and where they came from."""
    from dct.agents.policy import PolicyController
    from dct.controllers.factory import load_policy_controller
    from dct.policies.catalog import find_policy
    from dct.policies.load import load_shipped_controller
    from dct.registry import find_run

    if args.run:
        fast = load_policy_controller(find_run(args.runs_dir, args.run), recipe)
        source = f"run {args.run}"
    else:
        fast, source = load_shipped_controller(find_policy(args.policy), recipe), f"shipped policy {args.policy}"
    return fast, PolicyController(fast.learner, fast.checkpoint_step, torch=True), source


class _Recorded:
    """A controller that keeps every observation it is asked about (for replaying act() alone)."""

    def __init__(self, inner):
        self.inner, self.seen = inner, []

    def reset(self, *args, **kwargs):
        self.inner.reset(*args, **kwargs)

    def act(self, obs):
        self.seen.append(obs)
        return self.inner.act(obs)


class _Idle:
    """Zero-cost decisions: the leader's pace kept by nobody (commands 0, no partners)."""

    def __init__(self, n_agents: int):
        self.n_agents = n_agents

    def reset(self, n_envs: int, n_vehicles: int, env_mask=None) -> None:
        self._command = np.zeros((n_envs, self.n_agents))
        self._adjacency = np.zeros((n_envs, n_vehicles, n_vehicles), dtype=np.int8)

    def act(self, obs):
        return self._command, self._adjacency


def act_alone(controllers, observations, repeats: int) -> list[float]:
    """Median CPU s per act() over the episode's observations of each controller, interleaved."""
    spent: list[list[float]] = [[] for _ in controllers]
    for _ in range(repeats):
        for controller, out in zip(controllers, spent, strict=True):
            t0 = time.process_time()
            for obs in observations:
                controller.act(obs)
            out.append((time.process_time() - t0) / len(observations))
    return [statistics.median(s) for s in spent]


class _Layers:
    """The numpy act without its kernels (NumpyPolicy(compiled=False)): the reference the kernels match."""

    def __init__(self, learner):
        from dct.agents.numpy_policy import NumpyPolicy

        self.policy = NumpyPolicy(learner, compiled=False)

    def act(self, obs):
        return self.policy(obs)


def budgeted(args, tmp: Path) -> None:
    kernel = resolve_kernel(None)  # numba where it imports: the default
    recipe = load_recipe(QUICKSTART, [*BUDGETED, f"sim.kernel={kernel}"])
    reference = load_recipe(QUICKSTART, [*BUDGETED, "sim.kernel=numpy"])
    fast, slow, source = policy_controllers(args, recipe)
    recorded = _Recorded(fast)
    one_episode(recipe, recorded, None)  # warm-up: SUMO's network files, imports, numba, the observations
    runs, torch_runs, floors, numpy_kernel = [], [], [], []
    for k in range(args.budget_repeats):  # interleaved: numpy policy (with its table), torch, numpy kernel, floor
        spent: dict[str, float] = {}
        with timed(spent, budget_parts(kernel)):
            cpu, wall = one_episode(recipe, fast, _fresh(tmp, f"b{k}"))
        runs.append((cpu, wall, spent))
        torch_runs.append(one_episode(recipe, slow, _fresh(tmp, f"t{k}"))[0])
        numpy_kernel.append(one_episode(reference, fast, _fresh(tmp, f"n{k}"))[0])
        floors.append(one_episode(recipe, _Idle(recipe.n_agents), None)[0])
    cpu, wall, spent = sorted(runs, key=lambda r: r[0])[len(runs) // 2]
    torch_cpu, floor = statistics.median(torch_runs), statistics.median(floors)
    numpy_kernel_cpu = statistics.median(numpy_kernel)
    steps = len(recorded.seen)
    act_torch, act_layers, act_numpy = act_alone([slow, _Layers(fast.learner), fast], recorded.seen, args.repeats)
    mode = "numba kernels" if fast.fast.compiled else "numpy layers"
    print(f"act() alone, one platoon (E = 1, 5 agents), the budgeted episode's {steps} observations, median of "
          f"{args.repeats}; {_load()}")
    print(f"  torch (reference)    {act_torch * 1e6:7.0f} us/step")
    print(f"  numpy layers         {act_layers * 1e6:7.0f} us/step   ({act_torch / act_layers:.1f}x faster)")
    print(f"  numpy act ({mode}) {act_numpy * 1e6:7.0f} us/step   ({act_torch / act_numpy:.1f}x faster than "
          f"torch, {act_layers / act_numpy:.1f}x than the layers)")
    print(f"budgeted case: DCT-MARL policy ({source}), SUMO + C-V2X, 75 background veh/km, E = 1, one episode, "
          f"every step logged, sim.kernel {kernel}; median of {args.budget_repeats}; {steps} steps; {_load()}")
    print(f"  episode, numpy policy {cpu:7.3f} s CPU, {wall:.3f} s wall   (target <= {BUDGET_S:.3f} s: "
          f"{cpu / BUDGET_S:.1f}x over; paper {PAPER_S} s: {PAPER_S / cpu:.1f}x faster)")
    print(f"  episode, torch policy {torch_cpu:7.3f} s CPU   (numpy {torch_cpu / cpu:.2f}x faster)")
    print(f"  episode, numpy policy, sim.kernel numpy {numpy_kernel_cpu:7.3f} s CPU   "
          f"(sim.kernel {kernel} {numpy_kernel_cpu / cpu:.2f}x faster)")
    print(f"  floor: zero-cost controller, no logging {floor:7.3f} s CPU   ({floor / BUDGET_S:.1f}x the target)")
    add_row(args.summary, "budgeted episode vs its 0.19 s target (bench_eval.py)", cpu / BUDGET_S, "<= 1",
            cpu <= BUDGET_S, f"{cpu:.3f} s CPU, median of {args.budget_repeats}; sim.kernel {kernel}")
    print("  per step (CPU us; indented rows are part of the row above; timer overhead ~1 us a row):")
    for label in dict.fromkeys(label for _, _, label in budget_parts(kernel)):
        print(f"    {label:46s} {spent.get(label, 0.0) / steps * 1e6:7.0f}")
    top = ("act() (numpy policy)", "env.step", "MCAP write_step (encode, write)", "MCAP close")
    rest = cpu - sum(spent.get(k, 0.0) for k in top)
    print(f"    {'the rest (loop, finite check, traces)':46s} {rest / steps * 1e6:7.0f}")
    print(f"    {'total':46s} {cpu / steps * 1e6:7.0f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="path-cacc")
    ap.add_argument("--channel", default="abstract")
    ap.add_argument("--backend", default="numpy")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--run", help="a trained quickstart run (dct train recipes/quickstart.yaml) for the budgeted case")
    ap.add_argument("--policy", default="quickstart-dct-marl-s0",
                    help="the shipped policy of the budgeted case when no --run is given (dct policies)")
    ap.add_argument("--runs-dir", type=Path, default=Path(os.environ.get("DCT_RUNS_DIR", "runs")))
    ap.add_argument("--budget-repeats", type=int, default=3)
    ap.add_argument("--summary", type=Path, help="append the headline ratios to this file (run_all.py)")
    ap.add_argument("--e42-repeats", type=int, default=9, help="pairs (logged, bare) of the E = 42 part")
    ap.add_argument("--skip-budgeted", action="store_true", help="no budgeted case")
    ap.add_argument("--skip-e42", action="store_true", help="no logging overhead at E = 42")
    ap.add_argument("--skip-e1", action="store_true", help="no E = 1 classical episode (logging, scene)")
    ap.add_argument("--only-budgeted", action="store_true",
                    help="the budgeted case alone (and act() alone): no classical episodes, no E = 42")
    args = ap.parse_args()
    set_torch_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_e1 and not args.only_budgeted:
            classical(args, Path(tmp))
        if not args.skip_e42 and not args.only_budgeted:
            logging_at_e42(args, Path(tmp))
        if not args.skip_budgeted:
            budgeted(args, Path(tmp))


if __name__ == "__main__":
    main()
