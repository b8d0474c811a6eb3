"""`dct oracle`: the two optimal-control references on the episodes a method is judged on, as registry runs.

- oracle-preview: the perfect-preview centralised optimum (dct.controllers.preview), a lower bound no
  causal controller can beat on the same episodes;
- oracle-lqr: the causal centralised LQR with perfect information (dct.controllers.lqr), the value of
  perfect communication.

Each is an ordinary eval run of the recipe with its `algo` replaced (same eval profiles, splits, seeds,
channel and platoon), tagged `oracle_for` with what it is the reference of, so `compare`, `report` and the
figures read it like any method. The preview run's metrics.json also carries every episode's QP objective
(`oracle.qp_mean_s`), which its logged S_i must reproduce: the plan is played open loop through the same
environment (the safety filter off for it, each follower with its own lag of the episode), so a
difference means the environment did something the QP did not model (a collision) and the run fails
rather than report a bound that is not one. A sweep's oracle-preview cell is checked the same way.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import orjson

from dct.core.errors import DctError
from dct.core.recipe import Recipe, recipe_from_dict
from dct.loops.evaluate import evaluate
from dct.methods import ORACLES, method
from dct.registry import Run, write_bytes_atomic

# the logged all-CAV S_i of a preview episode may differ from its QP objective by round-off of the KKT solve
REPLAY_RTOL = 1e-6


def oracle_recipe(recipe: Recipe, name: str) -> Recipe:
    """`recipe` with its algo replaced by the oracle `name` (default settings), everything else kept."""
    if name not in ORACLES:
        raise DctError(f"{name!r} is not an oracle ({', '.join(ORACLES)})")
    data = recipe.model_dump(mode="json")
    data["algo"] = {"name": name}
    data["name"] = f"{recipe.name}-{name}"
    return recipe_from_dict(data, source=f"{recipe.name} with algo {name}")


def run_oracles(
    recipe: Recipe, runs_dir: Path, *, reference_of: str | None = None, which: tuple[str, ...] = ORACLES,
    progress: Callable[[str], Callable[[int], None] | None] | None = None,
) -> list[Run]:
    """One eval run per oracle in `which` on the recipe's eval episodes; `reference_of` names the run or
    recipe they are the yardstick of (run.json tag `oracle_for`). progress(name) gives each its callback."""
    runs = []
    for name in which:
        sub = oracle_recipe(recipe, name)
        controller = method(name).build()(sub.algo, sub.platoon)
        tags = {"oracle_for": reference_of or recipe.name}
        run = evaluate(sub, runs_dir, controller, parent=None, progress=progress(name) if progress else None, tags=tags)
        if getattr(controller, "solutions", None):
            record_preview(run, controller)
        runs.append(run)
    return runs


def record_preview(run: Run, controller) -> None:
    """Add each episode's QP objective to metrics.json and check the log reproduces it."""
    path = run.dir / "metrics.json"
    metrics = orjson.loads(path.read_bytes())
    sols = {(s.profile, s.seed): s for s in controller.solutions}
    metrics["oracle"] = {
        "episodes": [{"profile": s.profile, "seed": s.seed, "qp_mean_s": s.mean_s, "solver": s.method,
                      "iterations": s.iterations} for s in controller.solutions],  # fmt: skip
    }
    write_bytes_atomic(path, orjson.dumps(metrics, option=orjson.OPT_INDENT_2))
    for ep in metrics.get("per_episode") or []:
        sol = sols.get((ep["profile"], ep["seed"]))
        logged = float(np.mean([v for v in ep["metrics"]["string_stability"] if v is not None]))
        if sol is None or ep.get("collided") or not np.isclose(logged, sol.mean_s, rtol=REPLAY_RTOL, atol=1e-9):
            run.finish("failed")
            qp = "none" if sol is None else f"{sol.mean_s:.6g}"
            raise DctError(f"oracle-preview: episode {ep['profile']} (seed {ep['seed']}) logged S_i {logged:.6g}, its "
                           f"QP {qp}: the environment did not follow the plan (safety filter or collision); no bound "
                           "is reported")  # fmt: skip
