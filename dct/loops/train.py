"""Training loop: vector env, learner, replay, every step to MCAP, checkpoints as attachments, resume."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from dct.agents.schedule import lr_scale
from dct.analysis.loaders import resume_history
from dct.core import seeding
from dct.core.errors import RecipeError, RunFinished
from dct.core.recipe import BlackoutMixConfig, Recipe, recipe_to_yaml
from dct.core.step_arrays import raise_if_diverged
from dct.data.leaders import LeaderProfile, draw_profile, draw_weights, training_profiles
from dct.data.splits import test_split_refs
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.loops.evaluate import EpisodeAccumulator, episode_summary
from dct.loops.validate import check_training
from dct.platoon.safety import learner_transition
from dct.record.checkpoint import (
    checkpoint_bytes,
    checkpoint_name,
    error_line,
    load_checkpoint,
    restore_learner,
)
from dct.record.options import recorder_options
from dct.record.replay_buffer import drop_buffer, load_buffer, save_buffer
from dct.record.writer import McapRecorder
from dct.registry import Run, create_run
from dct.registry.lifecycle import run_lifecycle, stop_on_signals

ProgressFn = Callable[..., None]
UPDATE_LOG_EVERY = 50  # /train/update carries the mean of this many updates (keeps the log small)
NOT_LOSSES = {"alpha", "prior_accuracy"}  # learner statistics with their own /train/update fields


# --------------------------------------------------------------------------- episode draws
def blackout_window(cfg: BlackoutMixConfig, window_steps: int, dt_s: float, rng) -> tuple[int, int] | None:
    """One training episode's V2V blackout, episode steps [first, end) (None: no window this episode).

    A fraction of 0 draws nothing from rng; otherwise one draw decides the window and two more give its
    onset and duration (uniform in seconds, rounded to steps, cut at the episode's end)."""
    if cfg.fraction <= 0 or rng.random() >= cfg.fraction:
        return None
    first = min(int(round(rng.uniform(*cfg.onset_s) / dt_s)), window_steps)
    if cfg.duration_s is None:
        return first, window_steps + 1  # the rest of the episode, its final broadcast included
    steps = int(round(rng.uniform(*cfg.duration_s) / dt_s))
    return first, min(first + steps, window_steps + 1)


class EpisodeSampler:
    """Draws leader windows for training episodes: a random profile of the pool, a random offset, and
    (train.blackout) a V2V blackout window from a random stream of its own."""

    def __init__(self, pool: list[LeaderProfile], window_steps: int, random_offset: bool, rng, weights=None,
                 blackout: BlackoutMixConfig | None = None, blackout_rng=None, dt_s: float = 0.1):
        self.pool, self.window, self.random_offset, self.rng = pool, window_steps, random_offset, rng
        self.weights = weights
        self.blackout, self.blackout_rng, self.dt_s = blackout, blackout_rng, dt_s

    def draw(self) -> EpisodeSpec:
        prof = draw_profile(self.pool, self.weights, self.rng)
        high = prof.max_offset(self.window)
        offset = int(self.rng.integers(high + 1)) if self.random_offset and high > 0 else 0
        dark = None
        if self.blackout is not None:
            dark = blackout_window(self.blackout, self.window, self.dt_s, self.blackout_rng)
        return EpisodeSpec(profile=prof, offset=offset, blackout_steps=dark)

    def specs(self, n: int) -> list[EpisodeSpec]:
        return [self.draw() for _ in range(n)]


class LazySpecs:
    """next_specs for env.step: a spec is drawn only for an env that actually starts a new episode."""

    def __init__(self, sampler: EpisodeSampler):
        self.sampler, self.drawn = sampler, {}

    def __getitem__(self, e: int) -> EpisodeSpec:
        if e not in self.drawn:
            self.drawn[e] = self.sampler.draw()
        return self.drawn[e]


class UpdateLog:
    """Averages update statistics over UPDATE_LOG_EVERY updates before they go to /train/update."""

    def __init__(self):
        self.rows: list[dict[str, float]] = []

    def add(self, stats: dict[str, float]) -> None:
        self.rows.append(stats)

    def flush(self, env_steps: int, updates: int, env_steps_per_s: float | None = None) -> dict | None:
        if not self.rows:
            return None
        keys = {k for r in self.rows for k in r}
        mean = {k: float(np.mean([r[k] for r in self.rows if k in r])) for k in sorted(keys)}
        self.rows = []
        return {
            "env_steps": env_steps,
            "update": updates,
            "losses": {k: v for k, v in mean.items() if not k.startswith("grad_") and k not in NOT_LOSSES},
            "alpha": mean.get("alpha"),
            "prior_accuracy": mean.get("prior_accuracy"),
            "grad_norms": {k[5:]: v for k, v in mean.items() if k.startswith("grad_")},
            "env_steps_per_s": env_steps_per_s,
        }


class StepRate:
    """Env steps per wall-clock second since the previous call (the first: since the segment began), read
    when a /train/update is written: the log's own times are simulated, so the throughput is logged."""

    def __init__(self, env_steps: int):
        self.steps, self.t = env_steps, time.monotonic()

    def __call__(self, env_steps: int) -> float | None:
        now = time.monotonic()
        steps, seconds = env_steps - self.steps, now - self.t
        self.steps, self.t = env_steps, now
        return steps / seconds if steps > 0 and seconds > 0 else None


def progress_info(warm: bool, recent_returns) -> str:
    """The progress bar's note: the warm-up (random actions, train.warmup_steps) named while it lasts, and
    the mean return of the recent episodes once there are some."""
    ret = f"return {np.mean(recent_returns):8.1f}" if recent_returns else ""
    return " · ".join(x for x in ("warm-up" if warm else "", ret) if x) or "learning"


def refuse_test_split(recipe: Recipe) -> None:
    """A policy is judged on the test split because it never saw it: training on it is refused."""
    test = test_split_refs(recipe.leader.profiles) if recipe.leader.source != "synthetic" else []
    if test:
        raise RecipeError(f"leader.profiles: {', '.join(test)} belong to the test split (never train on it)")


# --------------------------------------------------------------------------- the loop
def steps_target(recipe: Recipe, max_steps: int | None) -> int:
    """The env steps a run trains to in all: train.total_steps, or fewer with max_steps (>= 1)."""
    if max_steps is not None and max_steps < 1:
        raise RecipeError(f"--max-steps must be at least 1 env step, got {max_steps}")
    return recipe.train.total_steps if max_steps is None else min(recipe.train.total_steps, max_steps)


@dataclass(frozen=True)
class StartPoint:
    """A training state a new run continues: its env steps, checkpoint dict, and where it came from
    ({"name", "folder"} of the shipped policy), recorded in run.json as `started_from`."""

    env_steps: int
    checkpoint: dict
    origin: dict


def keep_buffer(run: Run, learner, env_steps: int, finished: bool) -> None:
    """A training stopped short keeps its transitions for the resume; a finished one frees their disk. A
    buffer that cannot be written costs the resume its experience, not the run: it is noted in run.json."""
    if finished:
        drop_buffer(run.dir)
        return
    try:
        save_buffer(run.dir, learner.buffer, env_steps)
    except Exception as exc:  # noqa: BLE001 - whatever stops the write, the run itself is fine
        run.update(buffer_error=f"buffer.npz not written: {error_line(exc)}")


def train(
    recipe: Recipe, runs_dir, *, recipe_text: str | None = None, resume: Run | None = None,
    progress: ProgressFn | None = None, max_steps: int | None = None, tags: dict | None = None,
    on_start: Callable[[int], None] | None = None, start_from: StartPoint | None = None,
    buffer_on_stop: bool = True, tensorboard: bool = False,
) -> Run:
    """Train the recipe's learner; returns the run (status done, or interrupted on SIGINT/SIGTERM).

    The process holds the run's writer lock throughout: a second `resume` of a live run raises
    RunLocked, and a resume of a run that already reached its steps raises RunFinished. `on_start`
    gets the env steps the run starts from. A training that stops short of train.total_steps (a signal,
    --max-steps) keeps its replay buffer beside the run (buffer.npz, with the checkpoint of that step), and
    a resume from that checkpoint continues with it (run.json `resumes`, one record each); any other resume starts
    with an empty buffer (the checkpoint holds networks and optimisers, not transitions). `start_from`: a
    new run continues a training state from elsewhere (a shipped policy's state.pt, which has no buffer)
    exactly as `resume` would continue the run that wrote it without its buffer.npz. `buffer_on_stop`
    off: no buffer.npz (a Ray node's temporary copy of the run, which is deleted with the node's folder).
    `tensorboard`: also write the logged training scalars live to runs/<id>/tensorboard (TensorBoardTee)."""
    from dct.agents.learner import make_learner

    if not recipe.is_learning:
        raise RecipeError(f"algo {recipe.algo.name} does not learn: use `dct eval RECIPE`")
    refuse_test_split(recipe)
    check_training(recipe)
    cfg = recipe.train
    total = steps_target(recipe, max_steps)
    resolved = recipe_to_yaml(recipe)
    env_steps, log_ns, segment, ckpt = 0, 0, 0, None
    segment_t0 = time.monotonic()
    if resume is None:
        if start_from is not None:
            env_steps, ckpt = start_from.env_steps, start_from.checkpoint
            if env_steps >= total:
                raise RunFinished(f"{start_from.origin['name']} already has {env_steps:,} env steps of {total:,}: "
                                  "nothing to continue")  # fmt: skip
            log_ns, segment = int(ckpt["meta"]["log_ns"]), int(ckpt["meta"].get("segment", 0)) + 1
        run = create_run(
            runs_dir, recipe.name, recipe.seed, "train", recipe_text or resolved, resolved, tags=tags, locked=True,
            method=recipe.algo.name,
        )
        log_path = run.log_path
        if start_from is not None:
            run.update(started_from={**start_from.origin, "env_steps": env_steps})
    else:
        run = resume
        run.claim("training run")  # RunLocked while another process trains it
        try:
            env_steps, ckpt = load_checkpoint(run)
            if env_steps >= total:
                raise RunFinished(
                    f"run {run.id} already has {env_steps:,} env steps of {total:,}: nothing to resume "
                    "(raise train.total_steps with --set, or --max-steps, to train further)"
                )
        except BaseException:
            run.release()  # refused: the run stays as it was
            raise
        log_ns, segment = int(ckpt["meta"]["log_ns"]), int(ckpt["meta"].get("segment", 0)) + 1
        log_path = run.next_log_path()
        earlier_resumes = resume_history(run)  # before this resume rewrites resumed_from_step
        run.start_writing(resumed_from_step=env_steps)
    if on_start is not None:
        on_start(env_steps)

    recorder = env = None
    saved_at: list[int] = []

    def save(step: int) -> None:
        if saved_at and saved_at[-1] == step:
            return  # the last checkpoint is attached once, even when the final step is a checkpoint step
        meta = {"env_steps": step, "log_ns": log_ns, "segment": segment, "updates": updates,
                "episodes": int(env.episode.max()) + 1}
        if wall_base_s is not None:  # training wall time over every segment, the pauses between them left out
            meta["wall_s"] = round(wall_base_s + time.monotonic() - segment_t0, 3)
        recorder.attach(checkpoint_name(step), checkpoint_bytes(learner, meta), log_ns)
        saved_at.append(step)

    updates = int(ckpt["meta"].get("updates", 0)) if ckpt else 0
    # a checkpoint written before wall_s was recorded leaves the resumed segments' total unknown
    prior_wall_s = ckpt["meta"].get("wall_s") if ckpt else 0.0
    wall_base_s = float(prior_wall_s) if isinstance(prior_wall_s, int | float) else None
    # signals stop the loop through its flag (below): a Ctrl-C that still arrives as KeyboardInterrupt fails the run
    with run_lifecycle(run, interrupt=False) as life:
        life.end_fields = lambda: {"env_steps": env_steps, "updates": updates}

        def keep() -> None:  # after the log is whole: the slow part comes last
            if life.status != "failed" and buffer_on_stop:
                keep_buffer(run, learner, env_steps, finished=env_steps >= cfg.total_steps)

        def close() -> None:
            if recorder is not None:
                recorder.close()
            if env is not None:
                env.close()

        def last_checkpoint() -> None:
            if life.status != "failed":
                save(env_steps)
            pending = update_log.flush(env_steps, updates, rate(env_steps)) if recorder is not None else None
            if pending:
                recorder.write("/train/update", pending, log_ns)

        for cleanup in (keep, close, last_checkpoint):  # run in the reverse order
            life.on_exit(cleanup)
        E = recipe.sim.envs
        seed = seeding.stream_seed(recipe.seed, "segment", segment)
        torch.manual_seed(seeding.stream_seed(recipe.seed, "torch", segment))
        learner = make_learner(recipe, E)
        if ckpt is not None:
            restore_learner(learner, ckpt, run, env_steps)
        if resume is not None:
            rows, why = load_buffer(run.dir, learner.buffer, env_steps)
            resumed = {"from_step": env_steps, "buffer_rows": rows, **({"why_empty": why} if why else {})}
            run.update(resumes=[*earlier_resumes, resumed])
        pool = training_profiles(recipe.leader, recipe.platoon.dt_s, recipe.seed)
        sampler = EpisodeSampler(
            pool, recipe.leader.window_steps, recipe.leader.random_offset, seeding.rng(seed, "leader"),
            draw_weights(recipe.leader, pool), blackout=cfg.blackout, blackout_rng=seeding.rng(seed, "blackout"),
            dt_s=recipe.platoon.dt_s,
        )
        env = VecPlatoonEnv(recipe, n_envs=E, seed=seed, first_episode=int(ckpt["meta"]["episodes"]) if ckpt else 0)
        meta = {k: str(v) for k, v in run.info.items()}
        rate = StepRate(env_steps)
        recorder = McapRecorder(
            log_path, meta, {"recipe.yaml": resolved.encode()}, **recorder_options(recipe, run.info)
        )
        if tensorboard:
            from dct.record.tensorboard import TENSORBOARD_FOLDER, TensorBoardTee

            recorder = TensorBoardTee(recorder, run.dir / TENSORBOARD_FOLDER)

        dt_ns = int(round(recipe.platoon.dt_s * 1e9))
        next_ckpt = (env_steps // recipe.record.checkpoint_every_steps + 1) * recipe.record.checkpoint_every_steps
        update_credit, vec_steps = 0.0, 0
        recent_returns: deque[float] = deque(maxlen=20)
        acc, update_log = EpisodeAccumulator(), UpdateLog()
        specs = sampler.specs(E)
        life.restart_beat()

        with stop_on_signals() as flag:
            obs = env.reset(specs)
            learner.reset_envs(np.ones(E, dtype=bool))
            while env_steps < total and not flag["stop"]:
                warm = env_steps < cfg.warmup_steps
                command, adjacency, extras = learner.random_act(obs) if warm else learner.act(obs, explore=True)
                next_specs = LazySpecs(sampler)
                result = env.step(command, adjacency, next_specs=next_specs)
                raise_if_diverged(result.arrays)
                stored, reward = command, result.reward
                if recipe.safety.enabled:  # what the learner sees of the filter: safety.learner_transition
                    stored, reward = learner_transition(
                        command, result.arrays.command_mps2[:, 1:], result.arrays.safety_delta_mps2[:, 1:],
                        result.reward, recipe.safety,
                    )
                learner.store(extras, stored, reward, result.final_obs, result.terminated)
                env_steps += E
                vec_steps += 1
                log_ns += dt_ns
                if recipe.record.every_step:
                    recorder.write_step(result.arrays, log_ns)
                acc.add(result.arrays)
                done = result.terminated | result.truncated
                for e in np.flatnonzero(done):
                    summary = episode_summary(acc.trace(e, specs[e]), recipe, env_steps)
                    recorder.write("/train/episode", summary, log_ns)
                    recent_returns.append(float(np.mean(summary["returns"])))
                    specs[e] = next_specs[e]
                if done.any():
                    learner.reset_envs(done)
                    acc.prune(env.episode)
                obs = result.obs
                # updates: updates_per_step gradient steps per vector step, after the warm-up
                if not warm and learner.ready() and vec_steps % cfg.update_every_steps == 0:
                    update_credit += cfg.updates_per_step * cfg.update_every_steps
                    if cfg.lr_final_fraction is not None:
                        scale = lr_scale(env_steps, cfg.warmup_steps, cfg.total_steps, cfg.lr_final_fraction)
                        learner.set_lr_scale(scale)
                    while update_credit >= 1.0:
                        update_log.add(learner.update())
                        updates += 1
                        update_credit -= 1.0
                        if updates % UPDATE_LOG_EVERY == 0:
                            recorder.write("/train/update", update_log.flush(env_steps, updates, rate(env_steps)), log_ns)
                if env_steps >= next_ckpt:
                    save(env_steps)
                    next_ckpt += recipe.record.checkpoint_every_steps
                life.beat(env_steps=env_steps)
                if progress:
                    progress(E, info=progress_info(env_steps < cfg.warmup_steps, recent_returns))
            life.status = "interrupted" if flag["stop"] else "done"
    return run
