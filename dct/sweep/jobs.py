"""The jobs a sweep still has to run: one training per learning group that is not done, one
evaluation per cell that is not done, each a plain dict a child process or Ray task can take."""

from __future__ import annotations

from pathlib import Path

import yaml

from dct.sweep.store import SweepState


def _recipe_text(state: SweepState, key: str, data: dict, phase: str) -> str:
    head = f"# sweep {state.id}, cell {key} ({phase}); generated from {state.data['sweep_file']}\n"
    return head + yaml.safe_dump(data, sort_keys=False)


def cell_tags(state: SweepState, cell: dict) -> dict:
    """The tags of a cell's eval run (run.json `tags`): how the registry knows which cell it is."""
    return {"sweep": state.id, "cell": cell["key"], "group": cell["group"], "role": "eval",
            "axes": {**cell["values"], **cell["eval_values"]}}  # fmt: skip


def needs_training(state: SweepState, cell: dict) -> bool:
    """Whether a cell cannot be evaluated before a training run of its group finishes."""
    group = state.groups[cell["group"]]
    return bool(group["learning"]) and group["train_status"] != "done"


def pending_jobs(state: SweepState, runs_dir: Path, threads: int, parallel_jobs: int, train: bool = True) -> list[dict]:
    """Trainings (in group order), then evaluations (in cell order); the scheduler starts a learner's
    evaluation as soon as its group's training is done, before the trainings still pending. train=False:
    only the cells that need no training (classical controllers, oracles), and the evaluations of
    learners whose training is already done; the other learning cells stay pending for a later run."""

    def base(kind: str, job_id: str) -> dict:
        return {"kind": kind, "id": job_id, "sweep": state.id, "sweep_dir": str(state.dir.resolve()),
                "runs_dir": str(Path(runs_dir).resolve()), "threads": threads,
                "parallel_jobs": parallel_jobs}  # fmt: skip

    jobs = []
    todo = [c for c in state.cells if c["status"] != "done" and (train or not needs_training(state, c))]
    for group, info in state.groups.items():
        if info["learning"] and info["train_status"] != "done" and any(c["group"] == group for c in todo):
            key = next(c["key"] for c in todo if c["group"] == group)
            recipe, _ = state.recipes(key)
            job = base("train", f"train:{group}")
            job.update(group=group, recipe=recipe, recipe_text=_recipe_text(state, group, recipe, "train"),
                       resume_run=info.get("train_run"), start_from=info.get("start_from"),
                       tags={"sweep": state.id, "group": group, "role": "train", "axes": info["values"]})
            jobs.append(job)
    for cell in todo:
        _, recipe = state.recipes(cell["key"])
        job = base("eval", f"eval:{cell['key']}")
        job.update(cell=cell["index"], key=cell["key"], group=cell["group"], recipe=recipe,
                   recipe_text=_recipe_text(state, cell["key"], recipe, "eval"), tags=cell_tags(state, cell))
        jobs.append(job)
    return jobs
