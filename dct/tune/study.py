"""A resumable, seeded Optuna study of one classical controller, its trials evaluated in worker processes.

The study lives in a registry run: study.db (Optuna's RDB storage, sqlite) and tune.json (the settings),
so `dct tune --resume <id>` continues it. Trial 0 is the recipe's own controller; it fixes the jerk bound
(factor × its worst CAV's RMS jerk). A trial is feasible when it has no collision and its worst CAV's RMS
jerk is within the bound; the best trial is the feasible one with the lowest mean S_i.
"""

from __future__ import annotations

import math
import os
import signal
import time
import warnings
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path

import orjson

from dct.core import seeding
from dct.core.errors import DctError
from dct.core.recipe import (
    Recipe,
    apply_overrides,
    parse_override,
    parse_yaml,
    recipe_from_dict,
    recipe_to_yaml,
)
from dct.registry import Run, create_run, find_run
from dct.registry.lifecycle import run_lifecycle
from dct.tune.objective import evaluate_trial
from dct.tune.space import SPACES, defaults, space_for, suggest, with_params

STUDY_NAME = "dct-tune"
DEFAULT_TRIALS = 64
DEFAULT_EPISODES_PER_PROFILE = 4
DEFAULT_JERK_FACTOR = 1.2


class TuneError(DctError):
    """A recipe that cannot be tuned, or a run that is not a tuning study."""

    exit_code = 2


@dataclass
class TuneSettings:
    """Everything a study needs to be continued exactly (saved as tune.json in its run)."""

    algo: str
    trials: int = DEFAULT_TRIALS
    episodes_per_profile: int = DEFAULT_EPISODES_PER_PROFILE
    jerk_factor: float = DEFAULT_JERK_FACTOR
    study_seed: int = 0
    recipe_path: str | None = None  # the file tuned; the tuned recipe is written beside it by default
    overrides: list[str] = field(default_factory=list)
    jerk_bound_mps3: float | None = None  # set by trial 0


@dataclass(frozen=True)
class TrialReport:
    """What the progress display is told after each trial."""

    done: int
    total: int
    number: int
    value: float | None
    feasible: bool
    best_value: float | None
    best_number: int | None


def _quiet_optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna


def check_tunable(recipe: Recipe) -> tuple:
    if recipe.algo.name not in SPACES:
        raise TuneError(
            f"algo {recipe.algo.name} has no search space: dct tune takes {', '.join(SPACES)} "
            "(learning methods are trained, not tuned)"
        )
    return space_for(recipe.algo)


def start_study(recipe: Recipe, recipe_text: str, runs_dir: Path, settings: TuneSettings) -> Run:
    """A new registry run holding an empty study and its settings."""
    check_tunable(recipe)
    resolved = recipe_to_yaml(recipe)
    run = create_run(
        runs_dir, recipe.name, recipe.seed, "eval", recipe_text, resolved, tags={"tune": settings.algo},
        method=recipe.algo.name,
    )
    _save_settings(run, settings)
    return run


def open_study_run(runs_dir: Path, run_id: str) -> tuple[Run, TuneSettings]:
    run = find_run(runs_dir, run_id)
    path = run.dir / "tune.json"
    if not path.is_file():
        raise TuneError(f"run {run.id} is not a tuning study (it has no tune.json)")
    return run, TuneSettings(**orjson.loads(path.read_bytes()))


def _save_settings(run: Run, settings: TuneSettings) -> None:
    tmp = run.dir / ".tune.json.tmp"
    tmp.write_bytes(orjson.dumps(asdict(settings), option=orjson.OPT_INDENT_2))
    os.replace(tmp, run.dir / "tune.json")


def _storage(run: Run) -> str:
    return f"sqlite:///{(run.dir / 'study.db').resolve()}"


def _resolved(run: Run) -> dict:
    path = run.dir / "resolved.yaml"
    return parse_yaml(path.read_text(), source=str(path))


def _finished(study) -> list:
    """Trials that count against the budget: completed, or failed by an error of their own (a trial cut
    short by a stopped session failed without one and runs again)."""
    from optuna.trial import TrialState

    return [
        t
        for t in study.get_trials(deepcopy=False)
        if t.state == TrialState.COMPLETE or (t.state == TrialState.FAIL and "error" in t.user_attrs)
    ]


def _frozen(study, number: int):
    return study.get_trials(deepcopy=False)[number]


def feasible(trial) -> bool:
    return (
        trial.value is not None
        and bool(trial.constraints)
        and all(c <= 0 for c in trial.constraints.values())
    )


def best_trial(study):
    """The feasible completed trial of lowest mean S_i (None when there is none)."""
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if feasible(t)]
    return min(done, key=lambda t: (t.value, t.number)) if done else None


def _requeue(study, trials) -> None:
    """Trials a stopped session left running fail (without an error) and are queued again, same params."""
    from optuna.trial import TrialState

    for t in trials:
        study.tell(t.number, state=TrialState.FAIL)
        study.enqueue_trial(t.params, user_attrs={k: v for k, v in t.user_attrs.items() if k == "role"})


def _tell(study, trial, params: dict, result: dict | None, error: str | None, bound: float | None) -> None:
    from optuna.trial import TrialState

    trial.set_user_attr("recipe_params", params)
    if result is None:
        trial.set_user_attr("error", error or "unknown")
        study.tell(trial, state=TrialState.FAIL)
        return
    for key, value in result.items():
        trial.set_user_attr(key, value)
    # a diverged platoon ranks worst instead of handing the sampler a NaN
    value = result["mean_s"] if math.isfinite(result["mean_s"]) else 1e12
    jerk = result["max_rms_jerk_mps3"]
    trial.set_constraint("collisions", float(result["collisions"]))
    if bound is not None:
        trial.set_constraint("jerk_mps3", (jerk if math.isfinite(jerk) else 1e12) - bound)
    study.tell(trial, value)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _term_as_interrupt():
    """SIGTERM stops a study like Ctrl-C (resumably); returns the handler to restore (None off the main thread)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _raise_interrupt)


def run_study(
    run: Run,
    settings: TuneSettings,
    jobs: int = 1,
    time_budget_s: float | None = None,
    on_trial: Callable[[TrialReport], None] | None = None,
) -> dict:
    """Run (or continue) the study in `run` until settings.trials trials have finished or the time budget
    is spent; trials run `jobs` at a time, each in a spawned worker process (libsumo allows one
    simulation per process). Returns the summary (also written to the run). Ctrl-C stops it resumably."""
    import multiprocessing as mp

    optuna = _quiet_optuna()
    resolved = _resolved(run)
    recipe = recipe_from_dict(resolved, source=f"run {run.id}")
    space = check_tunable(recipe)
    n_before = len(optuna.load_study(study_name=STUDY_NAME, storage=_storage(run)).trials) if (
        run.dir / "study.db").exists() else 0  # fmt: skip
    # a resumed session reseeds the sampler by its starting point, so it does not replay the first draws
    sampler = optuna.samplers.TPESampler(
        seed=seeding.stream_seed(settings.study_seed, "tpe", n_before) % 2**32, constant_liar=True
    )
    study = optuna.create_study(
        study_name=STUDY_NAME,
        storage=_storage(run),
        direction="minimize",
        sampler=sampler,
        load_if_exists=True,
    )
    if n_before == 0:
        study.enqueue_trial(defaults(resolved, space), user_attrs={"role": "default"})
    _requeue(study, study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)))
    run.update(status="running", ended=None)
    run.heartbeat()
    ctx = mp.get_context("spawn")
    per_child = 1 if recipe.sim.backend == "sumo" else None
    t0 = time.monotonic()
    running: dict[Future, tuple] = {}

    def submit(pool) -> None:
        trial = study.ask()
        # an enqueued trial (the default, a requeued one) is given its fixed values
        params = suggest(trial, space)
        job = pool.submit(evaluate_trial, with_params(resolved, params), settings.episodes_per_profile,
                          settings.study_seed)  # fmt: skip
        running[job] = (trial, params)

    def collect(job: Future) -> None:
        trial, params = running.pop(job)
        try:
            result, error = job.result(), None
        except BrokenProcessPool:
            running[job] = (trial, params)  # not this trial's fault: it is requeued with the others
            raise
        except Exception as exc:  # a worker's failure is that trial's, the study goes on
            result, error = None, f"{type(exc).__name__}: {exc}"
        if (
            trial.user_attrs.get("role") == "default"
            and result is not None
            and settings.jerk_bound_mps3 is None
        ):
            settings.jerk_bound_mps3 = settings.jerk_factor * result["max_rms_jerk_mps3"]
            _save_settings(run, settings)
            study.set_user_attr("jerk_bound_mps3", settings.jerk_bound_mps3)
        _tell(study, trial, params, result, error, settings.jerk_bound_mps3)
        write_trials(run, study)
        if on_trial:
            best = best_trial(study)
            frozen = _frozen(study, trial.number)
            on_trial(TrialReport(
                done=len(_finished(study)), total=settings.trials, number=trial.number, value=frozen.value,
                feasible=feasible(frozen), best_value=best.value if best else None,
                best_number=best.number if best else None,
            ))  # fmt: skip

    previous = _term_as_interrupt()
    summary: dict | None = None

    def wrap_up() -> None:  # whatever stopped the study: the running trials requeued, the summary written
        nonlocal summary
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        from optuna.trial import TrialState

        left = [_frozen(study, trial.number) for trial, _ in running.values()]
        _requeue(study, [t for t in left if t.state == TrialState.RUNNING])  # stopped mid-trial
        summary = write_summary(run, study, settings, time.monotonic() - t0)

    # trial errors live in the study, not in run.json; Ctrl-C / SIGTERM: interrupted, resumable
    with run_lifecycle(run, record_error=False) as life:
        life.on_exit(wrap_up)
        try:
            with ProcessPoolExecutor(
                max_workers=max(1, jobs), mp_context=ctx, max_tasks_per_child=per_child
            ) as pool:
                try:
                    # trial 0 runs alone: every later trial is judged by the jerk bound it sets
                    if settings.jerk_bound_mps3 is None:
                        submit(pool)
                        collect(next(iter(running)))
                        if settings.jerk_bound_mps3 is None:
                            error = _frozen(study, 0).user_attrs.get("error")
                            raise TuneError(f"the recipe's own controller (trial 0) failed: {error}")
                    while True:
                        spent = time_budget_s is not None and time.monotonic() - t0 >= time_budget_s
                        while (
                            not spent
                            and len(running) < max(1, jobs)
                            and len(_finished(study)) + len(running) < settings.trials
                        ):
                            submit(pool)
                        if not running:
                            break
                        finished, _ = wait(running, return_when=FIRST_COMPLETED)
                        for job in finished:
                            collect(job)
                except BaseException:
                    for job in running:
                        job.cancel()
                    raise
            life.status = "done"
        except BrokenProcessPool:
            life.status = "interrupted"
            raise TuneError(f"a worker process died; `dct tune --resume {run.id}` continues the study") from None
    return summary


# --------------------------------------------------------------------------- the study's outputs
TRIAL_COLUMNS = ("number", "role", "state", "feasible", "mean_s", "max_rms_jerk_mps3", "collisions",
                 "collided_episodes", "episodes", "duration_s")  # fmt: skip


def trial_rows(study) -> list[dict]:
    """One row per trial: its recipe values, objective, constraints inputs and per-CAV S_i."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        attrs = t.user_attrs
        duration = (
            (t.datetime_complete - t.datetime_start).total_seconds()
            if t.datetime_complete and t.datetime_start
            else None
        )
        rows.append({
            "number": t.number,
            "role": attrs.get("role", "search"),
            "state": t.state.name.lower() + (" (interrupted)" if t.state.name == "FAIL" and "error" not in attrs else ""),
            "feasible": feasible(t),
            "mean_s": attrs.get("mean_s"),
            "max_rms_jerk_mps3": attrs.get("max_rms_jerk_mps3"),
            "collisions": attrs.get("collisions"),
            "collided_episodes": attrs.get("collided_episodes"),
            "episodes": attrs.get("episodes"),
            "duration_s": duration,
            "s_per_cav": attrs.get("s_per_cav"),
            "params": attrs.get("recipe_params", t.params),
            "error": attrs.get("error"),
        })  # fmt: skip
    return rows


def write_trials(run: Run, study) -> list[dict]:
    """trials.json and trials.csv (one column per tuned field) in the run; rewritten after each trial."""
    import csv
    import io

    rows = trial_rows(study)
    (run.dir / "trials.json").write_bytes(orjson.dumps(rows, option=orjson.OPT_INDENT_2))
    names = list(dict.fromkeys(p for r in rows for p in (r["params"] or {})))
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow([*TRIAL_COLUMNS, *names])
    for r in rows:
        writer.writerow([r[c] for c in TRIAL_COLUMNS] + [(r["params"] or {}).get(n) for n in names])
    (run.dir / "trials.csv").write_text(buf.getvalue())
    return rows


def importance(study) -> dict:
    """Parameter importance over the feasible trials: optuna's PED-ANOVA (its default fANOVA needs
    scikit-learn, which dct does not depend on); |Spearman rank correlation| with the objective when
    PED-ANOVA cannot run (too few trials). Values sum to 1."""
    import numpy as np

    optuna = _quiet_optuna()
    from optuna.trial import TrialState

    trials = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if feasible(t)]
    if len(trials) < 3:
        return {"method": None, "trials": len(trials), "values": {}}
    sub = optuna.create_study(direction="minimize")
    sub.add_trials(trials)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            values = optuna.importance.get_param_importances(
                sub, evaluator=optuna.importance.PedAnovaImportanceEvaluator()
            )
        method = "ped-anova"
    except (ValueError, RuntimeError, ZeroDivisionError):
        values, method = {}, None
    if not values or not all(math.isfinite(v) for v in values.values()) or sum(values.values()) <= 0:
        y = np.argsort(np.argsort([t.value for t in trials])).astype(float)
        values = {}
        for name in trials[0].params:
            x = np.argsort(np.argsort([t.params.get(name, 0.0) for t in trials])).astype(float)
            r = np.corrcoef(x, y)[0, 1] if x.std() > 0 else 0.0
            values[name] = abs(float(r)) if math.isfinite(r) else 0.0
        total = sum(values.values()) or 1.0
        values = {k: v / total for k, v in sorted(values.items(), key=lambda kv: -kv[1])}
        method = "spearman"
    return {"method": method, "trials": len(trials), "values": {k: float(v) for k, v in values.items()}}


def write_summary(run: Run, study, settings: TuneSettings, wall_s: float) -> dict:
    """summary.json and importance.json; best.yaml (the tuned recipe) when a feasible trial exists."""
    rows = write_trials(run, study)
    best = best_trial(study)
    default = next((r for r in rows if r["role"] == "default" and r["state"] == "complete"), None)
    imp = importance(study)
    (run.dir / "importance.json").write_bytes(orjson.dumps(imp, option=orjson.OPT_INDENT_2))
    summary = {
        "algo": settings.algo,
        "trials_finished": len(_finished(study)),
        "trials_target": settings.trials,
        "feasible": sum(r["feasible"] for r in rows),
        "objective": "mean over CAVs of the mean over episodes of S_i (training profiles, recipe channel)",
        "constraints": {"collisions": 0, "max_cav_rms_jerk_mps3": settings.jerk_bound_mps3},
        "episodes_per_trial": default["episodes"] if default else None,
        "default": default,
        "best": next((r for r in rows if best is not None and r["number"] == best.number), None),
        "importance": imp,
        "session_wall_s": wall_s,
    }
    if best is not None:
        (run.dir / "best.yaml").write_text(tuned_recipe_text(run, settings, summary))
    (run.dir / "summary.json").write_bytes(orjson.dumps(summary, option=orjson.OPT_INDENT_2))
    return summary


def _controller_overrides(overrides: list[str]) -> tuple[list[str], list[str]]:
    """(the overrides that choose the tuned controller: `algo`, `algo.*`, `name`; the others)."""
    kept, left = [], []
    for item in overrides:
        path = parse_override(item)[0]
        (kept if path in ("algo", "name") or path.startswith("algo.") else left).append(item)
    return kept, left


def tuned_recipe_text(run: Run, settings: TuneSettings, summary: dict) -> str:
    """The recipe file that was tuned with the best trial's values and `-tuned` appended to its name,
    under a header saying how it was tuned. Of the --set overrides used while tuning, those that chose
    the controller (`algo...`, `name`) are applied, since the values were tuned for it; the rest (e.g. a
    faster backend for the study) are not, and the header names them."""
    import copy

    import yaml

    kept, left = _controller_overrides(settings.overrides)
    source = parse_yaml((run.dir / "recipe.yaml").read_text(), source=f"run {run.id} recipe.yaml")
    source = apply_overrides(source, kept)
    best = summary["best"]
    resolved = _resolved(run)
    for path in best[
        "params"
    ]:  # a section the source leaves to its defaults (e.g. algo.fallback) is spelled out
        keys, node, full = path.split("."), source, resolved
        for key in keys[:-1]:
            full = full[key]
            if key not in node:
                node[key] = copy.deepcopy(full)
            node = node[key]
    data = with_params(source, best["params"])
    data["name"] = f"{source['name']}-tuned"[:64]
    recipe_from_dict(data, source="tuned recipe")  # it must load as it is written
    default = summary["default"] or {}
    header = [
        f"# {settings.algo} tuned by `dct tune` (study run {run.id}): trial {best['number']} of "
        f"{summary['trials_finished']}, seeded TPE (study seed {settings.study_seed}).",
        f"# Objective on the TRAINING profiles x {settings.episodes_per_profile} random windows each, recipe "
        "channel: mean S_i",
        f"#   {best['mean_s']:.4f} (default {default.get('mean_s', float('nan')):.4f}); no collision; worst CAV "
        f"RMS jerk {best['max_rms_jerk_mps3']:.3f} m/s^3 <= {settings.jerk_bound_mps3:.3f}",
        f"#   ({settings.jerk_factor} x the default's).",
    ]
    if kept:
        header.append(f"# Tuned with --set {' --set '.join(kept)} (applied below: they chose the controller).")
    if left:
        header.append(f"# Tuned with --set {' --set '.join(left)} (not applied below).")
    header.append(
        "# Tuned fields: " + ", ".join(best["params"]) + ". Everything else is the source recipe's."
    )
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)
    return "\n".join(header) + "\n" + body
