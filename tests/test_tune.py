"""`dct tune`: search spaces cover every gain, trials use training episodes only, constraints decide the best."""

from __future__ import annotations

import json
import typing

import optuna
import pytest
from pydantic import BaseModel

from dct.core.recipe import (
    AccConfig,
    DcaccConfig,
    DwocConfig,
    PathCaccConfig,
    PloegCaccConfig,
    load_recipe_dict,
    recipe_from_dict,
)
from dct.methods import DmpcCaccConfig, LqrCaccConfig
from dct.tune import objective, space, study

CONFIGS = {"acc": AccConfig, "path-cacc": PathCaccConfig, "ploeg-cacc": PloegCaccConfig, "dwoc": DwocConfig,
           "dcacc": DcaccConfig, "lqr-cacc": LqrCaccConfig, "dmpc-cacc": DmpcCaccConfig}
YARDSTICKS = ["lqr-cacc", "dmpc-cacc"]
SMALL = ["leader.window_steps=100", "eval.seeds=[0]"]


def numeric_fields(model: type[BaseModel], prefix: str = "algo") -> set[str]:
    """Every int/float field of a config, nested sections (the ACC fallback) included."""
    out = set()
    for name, f in model.model_fields.items():
        ann = f.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out |= numeric_fields(ann, f"{prefix}.{name}")
        elif ann in (int, float) or set(typing.get_args(ann)) & {int, float}:
            out.add(f"{prefix}.{name}")
    return out


def demo(algo: str, extra: list[str] | None = None) -> dict:
    data = load_recipe_dict("recipes/demo/path-cacc.yaml", [*SMALL, f"algo={{name: {algo}}}", *(extra or [])])
    return recipe_from_dict(data).model_dump(mode="json")


@pytest.mark.parametrize("algo", list(CONFIGS))
def test_space_covers_every_gain_and_its_bounds_are_valid(algo):
    params = space.SPACES[algo]
    fixed = set(space.FIXED.get(CONFIGS[algo], {}))
    searched = {p.path for p in params}
    assert searched | fixed == numeric_fields(CONFIGS[algo]) and not searched & fixed  # searched or fixed, not both
    resolved = demo(algo)
    for p in params:
        assert p.low <= space.get_path(resolved, p.path) <= p.high, p.path  # the default is inside
    for end in ("low", "high"):  # both corners load as a recipe
        recipe_from_dict(space.with_params(resolved, {p.path: getattr(p, end) for p in params}))


def test_every_tunable_method_is_tested_and_named_in_the_help():
    import inspect

    from dct.cli.tune_cmd import tune_command

    assert set(space.TUNABLE) == set(CONFIGS)
    help_text = inspect.signature(tune_command).parameters["recipe_file"].default.help
    assert all(name in help_text for name in space.TUNABLE), help_text


@pytest.mark.parametrize("algo", YARDSTICKS)
def test_yardstick_space_tunes_the_weights_and_the_active_degraded_mode(algo):
    """The cost weights (and DMPC's horizon) are searched; the degraded mode in use decides whether the ACC
    fallback gains or the Kalman filter join them."""
    acc = {p.path for p in space.space_for(recipe_from_dict(demo(algo)).algo)}
    kalman = {p.path for p in space.space_for(recipe_from_dict(demo(algo, ["algo.degraded=kalman"])).algo)}
    assert {"algo.q_speed", "algo.r_input", "algo.pred_accel_decay", "algo.max_age_ms"} <= acc & kalman
    assert {"algo.fallback.kp", "algo.fallback.kv"} <= acc - kalman
    assert "algo.kalman.jerk_std_mps3" in kalman - acc
    assert ("algo.horizon_steps" in acc) == (algo == "dmpc-cacc")
    assert "algo.q_spacing" not in acc | kalman


def test_round_sig():
    assert space.round_sig(0.412703188) == 0.4127
    assert space.round_sig(391.84) == 391.8
    assert space.round_sig(0.0) == 0.0


def test_tuning_episodes_come_from_the_training_pool_only():
    resolved = demo("path-cacc", ["leader.profiles=[i80_0400_veh2139, i80_0400_veh232]",
                                  "eval.profiles=[i80_0400_veh368]"])  # fmt: skip
    recipe = recipe_from_dict(resolved)
    batches = objective.tuning_batches(recipe, 3, study_seed=5)
    assert len(batches) == 3
    names = {s.profile.name for _, specs in batches for s in specs}
    assert names == {"i80_0400_veh2139", "i80_0400_veh232"}
    offsets = [s.offset for _, specs in batches for s in specs]
    assert len(set(offsets)) > 1  # random training windows, not the eval window
    again = objective.tuning_batches(recipe, 3, study_seed=5)
    assert [(seed, [s.offset for s in specs]) for seed, specs in again] == [
        (seed, [s.offset for s in specs]) for seed, specs in batches
    ]
    assert objective.tuning_batches(recipe, 3, study_seed=6)[0][0] != batches[0][0]


def test_trial_score_does_not_depend_on_the_eval_section():
    a = objective.evaluate_trial(demo("path-cacc"), 1, study_seed=0)
    b = objective.evaluate_trial(
        demo("path-cacc", ["eval.profiles=[i80_0400_veh232]", "eval.seeds=[4, 5]"]), 1, 0
    )
    assert a == b
    assert a["episodes"] == 1 and a["collisions"] == 0 and 0 < a["mean_s"] < 10
    assert a["max_rms_jerk_mps3"] == max(a["rms_jerk_per_cav_mps3"])
    c1_zero = objective.evaluate_trial(demo("path-cacc", ["algo.c1=0.0"]), 1, study_seed=0)
    assert c1_zero["mean_s"] != a["mean_s"]  # the tuned field reaches the controller


def result(mean_s: float, collisions: int = 0, jerk: float = 0.3) -> dict:
    return {"mean_s": mean_s, "max_rms_jerk_mps3": jerk, "collisions": collisions, "s_per_cav": [mean_s]}


def test_constraints_decide_the_best_trial():
    st = optuna.create_study(direction="minimize")
    outcomes = [
        result(0.20),
        result(0.05, collisions=1),
        result(0.08, jerk=0.5),
        result(0.12),
        result(float("inf")),
    ]
    for res in outcomes:
        trial = st.ask()
        trial.suggest_float("algo.kp", 0.1, 1.0)
        study._tell(st, trial, {"algo.kp": 0.5}, res, None, bound=0.36)
    trial = st.ask()
    study._tell(st, trial, {}, None, "RuntimeError: boom", bound=0.36)
    feasible = [study.feasible(t) for t in st.trials]
    assert feasible == [True, False, False, True, True, False]
    assert study.best_trial(st).number == 3  # lower S_i wins, but only among collision-free, smooth trials
    assert st.trials[4].value == 1e12  # a diverged platoon ranks last instead of poisoning the sampler
    assert len(study._finished(st)) == 6  # a trial's own error counts against the budget


def _assert_study_artefacts(run_dir, out, trials: int) -> tuple[dict, dict]:
    """A finished study's run directory holds every artefact, its summary counts `trials` finished trials,
    and the tuned recipe at `out` carries the best trial's parameters; returns (summary, tuned recipe)."""
    for name in ("study.db", "trials.csv", "trials.json", "importance.json", "summary.json", "best.yaml"):
        assert (run_dir / name).is_file(), name
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["trials_finished"] == trials
    tuned = load_recipe_dict(out)
    for path, value in summary["best"]["params"].items():
        assert space.get_path(tuned, path) == value
    return summary, tuned


@pytest.mark.slow
def test_cli_tune_writes_recipe_resumes_and_is_reproducible(runs_dir, tmp_path):
    from tests.test_cli import dct

    sets = [a for kv in SMALL for a in ("--set", kv)]
    out = tmp_path / "tuned.yaml"
    dct("tune", "recipes/demo/path-cacc.yaml", *sets, "--trials", "3", "-j", "2", "--episodes-per-profile", "1",
        "--out", str(out), "-q")  # fmt: skip
    [row] = json.loads(dct("runs", "--json").output)
    run_dir = runs_dir / row["id"]
    summary, tuned = _assert_study_artefacts(run_dir, out, trials=3)
    assert summary["default"]["number"] == 0
    assert tuned["name"] == "demo-path-cacc-tuned"
    assert tuned["leader"]["window_steps"] == 600  # the source file's text: --set overrides are not baked in
    assert len((run_dir / "trials.csv").read_text().splitlines()) == 1 + 3
    dct("tune", "--resume", row["id"][:24], "--trials", "5", "-j", "1", "--out", str(out), "-q")
    rows = json.loads((run_dir / "trials.json").read_text())
    assert [r["number"] for r in rows] == [0, 1, 2, 3, 4] and all(r["state"] == "complete" for r in rows)
    # a second study with the same seed draws the same parameters (the first 10 are TPE's seeded random
    # start-up draws, so one job at a time or two makes no difference to them)
    dct("tune", "recipes/demo/path-cacc.yaml", *sets, "--trials", "3", "-j", "1", "--episodes-per-profile", "1",
        "--out", str(tmp_path / "again.yaml"), "-q")  # fmt: skip
    other = next(r for r in json.loads(dct("runs", "--json").output) if r["id"] != row["id"])
    again = json.loads((runs_dir / other["id"] / "trials.json").read_text())
    assert [r["params"] for r in again] == [r["params"] for r in rows[:3]]
    dct("eval", "recipes/demo/path-cacc.yaml", *sets, "-q")
    plain = next(
        r["id"] for r in json.loads(dct("runs", "--json").output) if r["id"] not in (row["id"], other["id"])
    )
    assert "not a tuning study" in dct("tune", "--resume", plain, code=2).output
    assert "either a RECIPE" in dct("tune", code=2).output
    assert "has no search space" in dct("tune", "recipes/quickstart.yaml", code=2).output


@pytest.mark.slow
@pytest.mark.parametrize("algo", YARDSTICKS)
def test_cli_tunes_a_yardstick_from_its_defaults(algo, runs_dir, tmp_path):
    """A two-trial study of lqr-cacc / dmpc-cacc on the numpy backend: trial 0 is the default weights, the
    study keeps the same artefacts as the other methods', and the tuned recipe loads as that method's."""
    from tests.test_cli import dct

    out = tmp_path / "tuned.yaml"
    sets = ["--set", f"algo={algo}", "--set", f"name=demo-{algo}", *[a for kv in SMALL for a in ("--set", kv)]]
    dct("tune", "recipes/demo/path-cacc.yaml", *sets, "--trials", "2", "-j", "1", "--episodes-per-profile", "1",
        "--out", str(out), "-q")  # fmt: skip
    [row] = json.loads(dct("runs", "--json").output)
    summary, tuned = _assert_study_artefacts(runs_dir / row["id"], out, trials=2)
    assert summary["algo"] == algo
    default = CONFIGS[algo](name=algo)
    assert summary["default"]["params"]["algo.r_input"] == default.r_input
    assert summary["default"]["params"]["algo.fallback.kp"] == default.fallback.kp
    assert summary["default"]["collisions"] == 0 and summary["default"]["mean_s"] > 0
    assert tuned["algo"]["name"] == algo and tuned["name"] == f"demo-{algo}-tuned"
    recipe_from_dict(tuned)  # a valid recipe


def test_cli_tune_refuses_bad_yardstick_input_in_one_line(runs_dir, tmp_path):
    from tests.test_cli import dct

    sets = ["--set", "algo=lqr-cacc", "--set", "algo.r_input=-1"]
    res = dct("tune", "recipes/demo/path-cacc.yaml", *sets, "--out", str(tmp_path / "t.yaml"), code=2)
    assert "r_input" in res.output and len(res.output.strip().splitlines()) == 1, res.output
    res = dct("tune", "recipes/demo/path-cacc.yaml", "--set", "algo=oracle-lqr", code=2)
    assert "has no search space" in res.output and len(res.output.strip().splitlines()) == 1, res.output
    assert not (tmp_path / "t.yaml").exists() and not (runs_dir.exists() and any(runs_dir.iterdir()))  # nothing half-written


@pytest.mark.slow
def test_tuning_a_learner_recipe_as_a_classical_controller_writes_that_controller(runs_dir, tmp_path):
    """`--set algo=path-cacc` on a DCT-MARL recipe: the gains were tuned for PATH CACC, so the tuned
    recipe is a PATH CACC recipe (it failed to load as a DCT-MARL recipe with PATH's fields); the other
    overrides (a shorter window for the study) stay out of it, and the header says which went in."""
    from tests.test_cli import dct

    out = tmp_path / "tuned.yaml"
    sets = ["--set", "algo=path-cacc", "--set", "algo.c1=0", "--set", "name=qs-path", *[a for kv in SMALL for a in ("--set", kv)]]
    dct("tune", "recipes/quickstart.yaml", *sets, "--trials", "2", "-j", "1", "--episodes-per-profile", "1",
        "--out", str(out), "-q")  # fmt: skip
    tuned = load_recipe_dict(out)
    source = load_recipe_dict("recipes/quickstart.yaml")
    assert tuned["algo"]["name"] == "path-cacc" and tuned["name"] == "qs-path-tuned"
    assert tuned["leader"]["window_steps"] == source["leader"]["window_steps"] != 100
    [row] = json.loads(dct("runs", "--json").output)
    best = json.loads((runs_dir / row["id"] / "summary.json").read_text())["best"]
    for path, value in best["params"].items():
        assert space.get_path(tuned, path) == value
    header = [line for line in out.read_text().splitlines() if line.startswith("# Tuned with")]
    assert header == ["# Tuned with --set algo=path-cacc --set algo.c1=0 --set name=qs-path (applied below: they chose the controller).",
                      "# Tuned with --set leader.window_steps=100 --set eval.seeds=[0] (not applied below)."]  # fmt: skip
