"""`dct policies export`: a train run's checkpoint as a shipped policy (acting nets, recipe, meta.json)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import orjson

from dct.core.errors import PolicyError, RecipeError
from dct.core.recipe import STORED_RECIPE, Recipe, load_recipe_dict, recipe_from_dict, recipe_to_yaml
from dct.methods import label
from dct.policies.bundle import (
    FORMAT,
    SUMS_FILE,
    ShippedPolicy,
    check_name,
    record_sum,
    sha256,
    weights_bytes,
    write_policy,
)
from dct.policies.catalog import locate_policy, shipped_root
from dct.registry import Run, find_run, list_runs, now_iso


def run_recipe(run: Run) -> Recipe:
    """The run's resolved recipe as today's dct reads it."""
    return recipe_from_dict(load_recipe_dict(run.dir / STORED_RECIPE), source=f"run {run.id}")


def channel_summary(recipe: Recipe) -> str:
    """A few words on the channel, for the listing: model, then the loss and delay layers it has."""
    c = recipe.channel
    layer = {"abstract": c.abstract, "cv2x": c.impair}.get(c.model)
    extra = [] if layer is None else [f"{k.kind} {what}" for k, what in ((layer.loss, "loss"), (layer.delay, "delay"))
                                      if k.kind != "none"]  # fmt: skip
    return c.model + (f" + {', '.join(extra)}" if extra else "")


def export_policy(run: Run, name: str, runs_dir: Path, *, step: int | None = None, to_dir: Path | None = None,
                  force: bool = False, damage: list[str] | None = None, with_state: bool = False) -> ShippedPolicy:
    """Write `run`'s checkpoint (default: the last) as policy `name` under `to_dir` (default: the package's
    policies); the headline of the run's own eval at that checkpoint, when the registry has one, goes
    into meta.json. with_state: also the whole training state (state.pt: networks, optimisers, counters;
    no replay buffer), which `dct sweep --trained-from` resumes an unfinished training from."""
    from dct.agents.learner import make_learner
    from dct.record.checkpoint import load_checkpoint, restore_learner

    check_name(name)
    if run.info.get("kind") != "train":
        raise PolicyError(f"run {run.id} is an eval run: export the train run it evaluated ({run.info.get('parent')})")
    recipe = run_recipe(run)
    if not recipe.is_learning:
        raise RecipeError(f"run {run.id}: {recipe.algo.name} does not learn, there are no weights to export")
    folder = (shipped_root() if to_dir is None else Path(to_dir)) / name
    if folder.exists() and not force:
        raise PolicyError(f"{folder} exists; --force replaces it")
    step, ckpt = load_checkpoint(run, step, damage)
    learner = make_learner(recipe, 1)
    restore_learner(learner, ckpt, run, step)
    nets = {k: m.state_dict() for k, m in learner.acting_modules().items()}
    weights = weights_bytes(recipe.algo.name, nets)
    meta = {
        "name": name,
        "format": FORMAT,
        "method": recipe.algo.name,
        "label": label(recipe.algo.name),
        "seed": recipe.seed,
        "env_steps": step,
        "recipe": recipe.name,
        "channel": channel_summary(recipe),
        "nets": sorted(nets),
        "sha256": sha256(weights),
        "bytes": len(weights),
        "source_run": run.id,
        "source_git": run.info.get("git"),
        "exported": now_iso(),
        "training": training_record(run, ckpt["meta"]),
        "eval": source_eval(runs_dir, run, step, recipe),
    }
    state = checkpoint_body(ckpt) if with_state else None
    if state is not None:
        meta["state_sha256"] = sha256(state)
    curve = training_curve(run, upto=step)
    policy = write_policy(folder, weights, recipe_to_yaml(recipe), meta, force=force, curve=curve, state=state)
    if to_dir is None or (folder.parent / SUMS_FILE).is_file():  # the package's policies keep a hash list
        record_sum(folder.parent, name, meta["sha256"])
    return policy


def checkpoint_body(ckpt: dict) -> bytes:
    import io

    import torch

    buf = io.BytesIO()
    torch.save(ckpt, buf)
    return buf.getvalue()


def training_record(run: Run, ckpt_meta: dict) -> dict:
    """The exported checkpoint's env steps, updates and training wall time (summed over every log
    segment and any shipped state it started from, as the run recorded them under whatever load it had),
    the source run's status, the shipped state it started from and the resumes before it, if any."""
    record = {"env_steps": ckpt_meta.get("env_steps"), "updates": ckpt_meta.get("updates"),
              "wall_s": ckpt_meta.get("wall_s"), "run_status": run.status}  # fmt: skip
    if run.info.get("started_from"):
        record["started_from"] = run.info["started_from"]
    from dct.analysis.loaders import resume_history

    resumes = [r for r in resume_history(run) if not isinstance(r.get("from_step"), int) or r["from_step"] < record["env_steps"]]
    if resumes:  # the resumes before the exported checkpoint
        record["resumes"] = resumes
    return record


def training_curve(run: Run, upto: int | None = None) -> dict | None:
    """The run's episode returns against env steps up to `upto` (the report's reward curve), preceded by
    the curve of the shipped state it started from; None without any episode."""
    from dct.analysis.loaders import train_summaries
    from dct.analysis.plots import reward_curve_data

    steps, returns = reward_curve_data(train_summaries(run))
    keep = steps <= upto if upto is not None else np.ones(steps.size, bool)
    points = [(int(s), None if np.isnan(r) else round(float(r), 4)) for s, r in zip(steps[keep], returns[keep], strict=True)]
    origin = origin_policy(run)
    try:
        earlier = origin.curve() if origin is not None else None
    except PolicyError:
        earlier = None  # an unreadable curve of the first half: this run's own episodes still count
    if earlier is not None:
        first = points[0][0] if points else int(origin.meta["env_steps"]) + 1
        points = [(s, r) for s, r in zip(*earlier, strict=True) if s < first] + points
    if not points:
        return None
    return {"env_steps": [s for s, _ in points], "mean_return": [r for _, r in points]}


def origin_policy(run: Run) -> ShippedPolicy | None:
    """The shipped state a run started from (run.json `started_from`), if it is still readable here."""
    origin = run.info.get("started_from")
    if not origin:
        return None
    try:
        return locate_policy(origin["name"], origin.get("folder"), origin.get("sha256"))
    except PolicyError:
        return None


def source_eval(runs_dir: Path, run: Run, step: int, recipe: Recipe) -> dict | None:
    """Headline of the newest done eval of `run` at checkpoint `step` on the run's own recipe, unchanged
    but for its name (a sweep's cell may rename it): the eval `dct eval --policy NAME` repeats; None when
    the registry holds none."""
    for row in list_runs(runs_dir, status="done", kind="eval"):
        if row.get("parent") != run.id or row.get("checkpoint") != step:
            continue
        ev = find_run(runs_dir, row["id"])
        try:
            same = recipe.same_experiment(run_recipe(ev))
            metrics = orjson.loads((ev.dir / "metrics.json").read_bytes())
        except (RecipeError, OSError, orjson.JSONDecodeError):
            continue
        if same:
            test = (metrics.get("splits") or {}).get("test")
            return {"eval_run": ev.id, **headline(metrics), **({"test": headline(test)} if test else {})}
    return None


def headline(metrics: dict) -> dict:
    """Episodes, collided episodes and S_i per CAV with its mean over CAVs, from a metrics.json summary."""
    per_cav = (metrics.get("metrics") or {}).get("string_stability", {}).get("mean") or []
    finite = [x for x in per_cav if x is not None]
    return {
        "episodes": metrics.get("episodes"),
        "collided_episodes": metrics.get("collided_episodes"),
        "string_stability": per_cav,
        "mean_string_stability": float(np.mean(finite)) if finite else None,
    }
