"""Evaluation loop: a controller (classical or a trained policy) over the recipe's eval profiles x seeds."""

from __future__ import annotations

import os
import shutil
import socket
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from operator import attrgetter
from pathlib import Path

import numpy as np
import orjson

from dct.analysis.episodes import EpisodeTrace
from dct.analysis.loaders import load_traces
from dct.analysis.metrics import episode_metrics, run_metrics
from dct.controllers.plugin import controller_provenance
from dct.core import seeding
from dct.core.errors import ControllerError, DctError
from dct.core.recipe import Recipe, recipe_to_yaml
from dct.core.step_arrays import StepArrays, raise_if_diverged, with_active
from dct.data.leaders import resolve_profile
from dct.data.splits import eval_refs, eval_window_steps
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.record.options import recorder_options
from dct.record.writer import McapRecorder, NullRecorder
from dct.registry import Run, create_run, write_bytes_atomic
from dct.registry.lifecycle import run_lifecycle

ProgressFn = Callable[[int], None]


@dataclass
class EpisodeAccumulator:
    """Collects one vector env's StepArrays in memory so each finished episode can be summarised."""

    steps: deque[StepArrays] = field(default_factory=deque)

    def add(self, arrays: StepArrays) -> None:
        self.steps.append(arrays)

    def prune(self, current_episode: np.ndarray) -> None:
        """Drop steps of episodes every env has finished (training keeps only running episodes)."""
        while self.steps and np.all(self.steps[0].episode < current_episode):
            self.steps.popleft()

    def trace(self, e: int, spec: EpisodeSpec) -> EpisodeTrace:
        """The trace of env e's current episode (its steps since it began)."""
        return self.traces([e], {e: spec})[e]

    def traces(self, envs, specs) -> dict[int, EpisodeTrace]:
        """trace(e, specs[e]) of each env in `envs`. Envs whose episodes began at the same step (an eval
        batch: all of them) share one np.stack per field over the steps, so E envs ending together cost
        one pass over the steps instead of E."""
        steps = list(self.steps)
        episodes = np.stack([s.episode for s in steps])  # (T, E)
        current = episodes == episodes[-1]
        # each env's episode is a suffix of the steps (episode numbers only grow): where it starts
        begins = np.where(current.all(axis=0), 0, len(steps) - np.argmin(current[::-1], axis=0))
        groups: dict[int, list[int]] = {}
        for e in envs:
            groups.setdefault(int(begins[e]), []).append(int(e))
        out = {}
        for begin, members in groups.items():
            rows = steps[begin:]
            safety = rows[-1].safety_delta_mps2 is not None
            names = (*_TRACED, *(("safety_delta_mps2",) * safety))
            # one np.concatenate per field, reshaped to (T, ...): np.stack's Python call per step costs
            # more than the copy at an episode's 600 steps (the same arrays, the same bytes)
            columns = zip(*map(attrgetter(*names), rows), strict=True)
            stacked = {name: np.concatenate(parts).reshape(len(parts), *np.shape(parts[0]))
                       for name, parts in zip(names, columns, strict=True)}
            for e in members:
                pick = {name: np.ascontiguousarray(a[:, e]) for name, a in stacked.items()}
                spec = specs[e]
                out[e] = EpisodeTrace(
                    env=e, episode=int(rows[-1].episode[e]), profile=spec.profile.name, seed=spec.seed,
                    adjacency_logged=np.ones(len(rows), dtype=bool),
                    safety_delta_mps2=pick.pop("safety_delta_mps2", None), **pick,
                )
        return out


_TRACED = ("step", "t_s", "position_m", "speed_mps", "accel_mps2", "command_mps2", "gap_m", "spacing_error_m",
           "speed_error_mps", "reward", "collided", "delay_ms", "dropped", "adjacency")  # EpisodeTrace's arrays


def episode_summary(trace: EpisodeTrace, recipe: Recipe, env_steps: int = 0) -> dict:
    """The /train/episode message of a finished episode."""
    returns = np.nansum(trace.reward[:, 1:], axis=0)
    collisions = int(np.sum(trace.collided))
    return {
        "env": trace.env,
        "episode": trace.episode,
        "step": int(len(trace.t_s)),
        "profile": trace.profile or "",
        "seed": int(trace.seed or 0),
        "length_steps": int(len(trace.t_s)),
        "terminated": bool(collisions > 0),
        "returns": [round(float(x), 6) for x in returns],
        "collisions": collisions,
        "metrics": episode_metrics(trace, recipe.platoon.dt_s, recipe.eval.comfort_norm_mps2),
        "env_steps": env_steps,
    }


class DecisionTimer:
    """Wraps a controller and records the wall time of every act() (the decision latency)."""

    def __init__(self, inner):
        self.inner = inner
        self.act_ns: list[int] = []
        self.envs: list[int] = []
        self._n_envs = 1

    def reset(self, n_envs: int, n_vehicles: int, env_mask=None) -> None:
        self._n_envs = n_envs
        self.inner.reset(n_envs, n_vehicles, env_mask)

    @property
    def wants_preview(self) -> bool:
        return bool(getattr(self.inner, "wants_preview", False))

    def preview(self, *args) -> None:
        self.inner.preview(*args)

    @property
    def wants_lags(self) -> bool:
        return bool(getattr(self.inner, "wants_lags", False))

    @property
    def plays_unfiltered(self) -> bool:
        return bool(getattr(self.inner, "plays_unfiltered", False))

    def lags(self, tau_s) -> None:
        self.inner.lags(tau_s)

    def act(self, obs):
        t0 = time.perf_counter_ns()
        out = self.inner.act(obs)
        self.act_ns.append(time.perf_counter_ns() - t0)
        self.envs.append(self._n_envs)
        return out

    def summary(self, wall_s: float, platoon_steps: int, parallel_jobs: int) -> dict:
        """act() per call (E platoons batched), per platoon-step, and the whole eval per platoon-step."""
        import numpy as np

        ms = np.asarray(self.act_ns, dtype=np.float64) / 1e6
        per_platoon = ms / np.maximum(np.asarray(self.envs, dtype=np.float64), 1.0)
        return {
            "act_calls": int(ms.size),
            "act_mean_ms": float(ms.mean()) if ms.size else None,
            "act_p50_ms": float(np.median(ms)) if ms.size else None,
            "act_p95_ms": float(np.percentile(ms, 95)) if ms.size else None,
            "act_per_platoon_step_ms": float(per_platoon.mean()) if ms.size else None,
            "mean_envs_per_call": float(np.mean(self.envs)) if self.envs else None,
            "eval_wall_s": wall_s,
            "platoon_steps": platoon_steps,
            "eval_per_platoon_step_ms": 1e3 * wall_s / platoon_steps if platoon_steps else None,
            "parallel_jobs": parallel_jobs,
            "host": socket.gethostname(),
            "cpu_count": os.cpu_count(),
        }


@dataclass(frozen=True)
class EvalBatch:
    """Episodes that run side by side in one vector env: one seed, one window length."""

    seed: int
    window_steps: int
    specs: list[EpisodeSpec]


def _refs_by_window(recipe: Recipe) -> dict[int, list[str]]:
    """The eval refs by episode length: the test split's TEST_WINDOW_STEPS (its leaders are 50-59 s long),
    leader.window_steps for the rest; names only, no profile loaded."""
    window = recipe.leader.window_steps
    groups: dict[int, list[str]] = {}
    for ref in eval_refs(recipe.eval.profiles, recipe.eval.splits):
        steps = eval_window_steps(ref, window)
        groups.setdefault(steps, []).append(ref)
    return groups


def eval_batches(recipe: Recipe) -> list[EvalBatch]:
    """Every eval profile x seed pair is one episode; each window length (_refs_by_window) rides in batches
    of its own. Each profile is loaded once, whatever the number of seeds."""
    dt_s = recipe.platoon.dt_s
    groups = {
        steps: [resolve_profile(ref, recipe.leader, dt_s) for ref in refs]
        for steps, refs in _refs_by_window(recipe).items()
    }
    return [
        EvalBatch(seed, steps, [EpisodeSpec(profile=p, offset=recipe.eval.offset_steps, seed=seed) for p in profiles])
        for seed in recipe.eval.seeds
        for steps, profiles in groups.items()
    ]


def run_episodes(
    recipe: Recipe, controller, recorder, progress: ProgressFn | None = None, time_offset_ns: int = 0,
    on_trace: Callable[[EpisodeTrace], None] | None = None, check_commands: bool = False,
) -> int:
    """Drive `controller` over every eval episode, logging each step; returns the last log time (ns).

    on_trace sees every finished episode's trace (the blackout suite's re-convergence times); check_commands:
    see drive_batch."""
    dt_ns = int(round(recipe.platoon.dt_s * 1e9))
    log_ns = time_offset_ns
    # episode numbers stay unique across the seed batches of one run
    batches = eval_batches(recipe)
    for first_episode, batch in enumerate(batches):
        seed, specs, main = batch.seed, batch.specs, batch.window_steps == recipe.leader.window_steps
        batch_recipe = _fcd_per_seed(recipe, seed, "" if main else ".test") if len(batches) > 1 else recipe
        if not main:
            leader = batch_recipe.leader.model_copy(update={"window_steps": batch.window_steps})
            batch_recipe = batch_recipe.model_copy(update={"leader": leader})
        # the recipe's own episodes keep the streams they always had; the test batches get their own
        stream = seeding.stream_seed(recipe.seed, "eval" if main else "eval-test", seed)

        def log_step(arrays: StepArrays) -> None:
            nonlocal log_ns
            log_ns += dt_ns
            recorder.write_step(arrays, log_ns)
            if progress:
                progress(int(np.sum(arrays.active)))

        def log_end(trace: EpisodeTrace) -> None:
            recorder.write("/train/episode", episode_summary(trace, recipe), log_ns)
            if on_trace:
                on_trace(trace)

        drive_batch(batch_recipe, controller, stream, specs, first_episode=first_episode, on_step=log_step,
                    on_end=log_end, where=f"seed {seed}", check_commands=check_commands)  # fmt: skip
    return log_ns


def drive_batch(
    recipe: Recipe, controller, env_seed: int, specs: list[EpisodeSpec], *, first_episode: int = 0,
    on_step: Callable[[StepArrays], None] | None = None, on_end: Callable[[EpisodeTrace], None] | None = None,
    where: str = "", check_finite: bool = True, check_commands: bool = False,
) -> list[EpisodeTrace]:
    """Drive `controller` over one batch of episodes side by side in one vector env until each has ended
    (its window or a collision); returns their traces in the order of `specs`.

    on_step sees every step's arrays (`active`: the envs whose episode still runs), on_end each finished
    episode's trace, right after that step. With check_finite a non-finite state raises PhysicsDiverged
    naming env, episode, step and vehicle (`where` adds context, e.g. the eval seed). With check_commands
    (a plugin's controller, whose bugs are not dct's physics) a command of the wrong shape or a non-finite
    one raises ControllerError first, with the same context.
    """
    if getattr(controller, "plays_unfiltered", False) and recipe.safety.enabled:
        # the preview bound's plan optimises a relaxation without the safety filter: capped, it would be
        # neither its optimum nor a bound (dct.controllers.preview)
        recipe = recipe.model_copy(update={"safety": recipe.safety.model_copy(update={"enabled": False})})
    env = VecPlatoonEnv(recipe, n_envs=len(specs), seed=env_seed, first_episode=first_episode)
    traces: list = [None] * len(specs)
    try:
        obs = env.reset(specs)
        controller.reset(env.E, env.N)
        if getattr(controller, "wants_lags", False):
            # privileged references (the oracles) model each follower with its own lag of the episode
            # (drawn per vehicle under platoon.tau_range_s); no deployable method is told it
            controller.lags(env.tau_s[:, 1:].copy())
        if getattr(controller, "wants_preview", False):
            # privileged references (oracle-preview) see the leader's whole window; no deployable method does
            episodes = [(spec.profile.name, spec.seed) for spec in specs]
            controller.preview(env.leader_speed.copy(), env.leader_accel.copy(), episodes)
        acc = EpisodeAccumulator()
        done = np.zeros(env.E, dtype=bool)
        for _ in range(env.T):
            if check_commands:
                command, adjacency = _checked_act(controller, obs, env, where)
                raise_if_bad_command(command, env, ~done, where)
            else:
                command, adjacency = controller.act(obs)
            result = env.step(command, adjacency)
            running = ~done
            arrays = with_active(result.arrays, running)  # a fresh mask each step: the recorder keeps it
            if check_finite:
                raise_if_diverged(arrays, where)
            if on_step:
                on_step(arrays)
            acc.add(arrays)
            obs = result.obs
            # the usual step: two tests on Python lists, no arrays (ndarray.any() costs several times more
            # for these few envs: numpy's reduction wrapper)
            if not (any(result.terminated.tolist()) or any(result.truncated.tolist())):
                continue
            ended = (result.terminated | result.truncated) & running
            if not ended.any():
                continue
            envs = np.flatnonzero(ended).tolist()
            finished = acc.traces(envs, specs)
            for e in envs:
                traces[e] = finished[e]
                if on_end:
                    on_end(traces[e])
            done |= ended
            if done.all():
                break
    finally:
        env.close()
    return traces


def _checked_act(controller, obs, env: VecPlatoonEnv, where: str):
    """A plugin's act(obs): its exception becomes a ControllerError naming the step (one line, exit 2)."""
    try:
        command, adjacency = controller.act(obs)
    except DctError:
        raise
    except Exception as exc:  # the plugin's bug, not dct's: shown as its message
        context = f" ({where})" if where else ""
        message = " ".join(str(exc).split())
        raise ControllerError(f"the controller's act() failed at episode {int(env.episode[0])} step "
                              f"{int(env.step_in_episode[0])}: {type(exc).__name__}: {message}{context}") from None
    return command, adjacency


def raise_if_bad_command(command, env: VecPlatoonEnv, active: np.ndarray, where: str = "") -> None:
    """ControllerError when a controller's commands are not (E, N-1) finite numbers for the running envs:
    the env, episode, step and vehicle of the first bad one (an outside controller's bug, not physics)."""
    context = f" ({where})" if where else ""
    shape = getattr(command, "shape", None)
    if shape != (env.E, env.N - 1):
        raise ControllerError(f"the controller's act() returned commands of shape {shape}, expected "
                              f"{(env.E, env.N - 1)} (envs, followers){context}")
    bad = ~np.isfinite(np.asarray(command, dtype=np.float64)) & active[:, None]
    if bad.any():
        e, i = (int(x) for x in np.argwhere(bad)[0])
        raise ControllerError(f"the controller's command is {command[e, i]} at env {e} episode "
                              f"{int(env.episode[e])} step {int(env.step_in_episode[e])}: vehicle {i + 1}{context}")


def _fcd_per_seed(recipe: Recipe, seed: int, tag: str = "") -> Recipe:
    """Each batch runs its own SUMO: give each its own FCD file (name.seedN[.test].xml), no overwriting."""
    path = recipe.sim.sumo.fcd_path
    if not path:
        return recipe
    p = Path(path)
    sumo = recipe.sim.sumo.model_copy(update={"fcd_path": str(p.with_name(f"{p.stem}.seed{seed}{tag}{p.suffix}"))})
    return recipe.model_copy(update={"sim": recipe.sim.model_copy(update={"sumo": sumo})})


def total_eval_steps(recipe: Recipe) -> int:
    """Platoon steps of the whole eval (a progress bar's total), counted from the names: no profile is loaded."""
    return len(recipe.eval.seeds) * sum(steps * len(refs) for steps, refs in _refs_by_window(recipe).items())


def write_metrics(run: Run, recipe: Recipe, extra: dict | None = None) -> dict:
    """Derive metrics.json from the run's log (the log is the source of truth); `log_damage` says what a
    damaged log lost (null: the log is whole), `undefined` why a null metric has no value."""
    traces, damage = load_traces(run, topics=())
    metrics = run_metrics(traces, recipe.platoon.dt_s, recipe.eval.comfort_norm_mps2)
    metrics.update(extra or {})
    metrics["log_damage"] = damage.as_dict() if damage else None
    metrics["undefined"] = undefined_reasons(metrics)
    write_bytes_atomic(run.dir / "metrics.json", orjson.dumps(metrics, option=orjson.OPT_INDENT_2))
    return metrics


def evaluate(
    recipe: Recipe, runs_dir: Path, controller, *, recipe_text: str | None = None, parent: str | None = None,
    progress: ProgressFn | None = None, tags: dict | None = None, log: bool = True, parallel_jobs: int = 1,
) -> Run:
    """A new eval run: every episode logged to runs/<id>/log.mcap, then metrics.json derived from it and
    timing.json with the controller's decision latency. run.json's `method` says what evaluated (name,
    import path, distribution, version, editable, source hash: dct.controllers.plugin.controller_provenance);
    A recipe's plugin (algo.name module:Class or an entry point) that returns unusable commands
    (ControllerError) leaves no run behind; any other controller's divergence is a failed run."""
    provenance = controller_provenance(controller, recipe)
    resolved = recipe_to_yaml(recipe)
    run = create_run(
        runs_dir, recipe.name, recipe.seed, "eval", recipe_text or resolved, resolved, parent=parent, tags=tags,
        locked=True, method=provenance["name"],
    )
    checkpoint = getattr(controller, "checkpoint_step", None)  # which checkpoint a trained policy came from
    try:
        return _evaluate_into(run, recipe, controller, provenance, checkpoint, resolved, progress, log, parallel_jobs)
    except ControllerError:
        # the controller's fault, found mid-run: its partial log measures nothing, so no run stays
        shutil.rmtree(run.dir, ignore_errors=True)
        raise


def _evaluate_into(run: Run, recipe: Recipe, controller, provenance: dict, checkpoint, resolved: str,
                   progress: ProgressFn | None, log: bool, parallel_jobs: int) -> Run:
    with run_lifecycle(run, finish_done=False) as life:  # done once metrics.json is written (below)
        run.update(code=provenance)
        if checkpoint is not None:
            run.update(checkpoint=checkpoint)
        meta = {k: str(v) for k, v in run.info.items()}
        recorder = (
            McapRecorder(run.log_path, meta, {"recipe.yaml": resolved.encode()}, **recorder_options(recipe, run.info))
            if log
            else NullRecorder()
        )
        life.on_exit(recorder.close)
        timer = DecisionTimer(controller)
        t0 = time.perf_counter()
        plugin = provenance["plugin"] and provenance["name"] == recipe.algo.name
        run_episodes(recipe, timer, recorder, life.beating(progress), check_commands=plugin)
        life.status = "done"
    try:
        timing = timer.summary(time.perf_counter() - t0, total_eval_steps(recipe), parallel_jobs)
        write_bytes_atomic(run.dir / "timing.json", orjson.dumps(timing, option=orjson.OPT_INDENT_2))
        if log:
            write_metrics(run, recipe, {"checkpoint": checkpoint})
    except BaseException:
        run.finish("failed")
        raise
    run.finish("done")  # after metrics.json: a done eval run has its metrics
    return run


def undefined_reasons(metrics: dict) -> dict[str, str]:
    """Why a metric of metrics.json is null for some CAV (instead of a silent null)."""
    reasons = {}
    cavs = metrics.get("cavs") or []
    for name, agg in (metrics.get("metrics") or {}).items():
        means = agg.get("mean") if isinstance(agg, dict) else None
        if isinstance(means, list) and any(m is None for m in means):
            missing = [cavs[i] if i < len(cavs) else str(i) for i, m in enumerate(means) if m is None]
            reasons[name] = f"null for {', '.join(missing)}: no episode gave it a finite value"
    if not metrics.get("episodes"):
        reasons["*"] = "no finished episode in the log"
    return reasons
