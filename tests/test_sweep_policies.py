"""A sweep that survives a lost registry: its shipped policies stand in for its trainings on a new machine."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dct.analysis.loaders import train_summaries
from dct.analysis.plots import reward_curve_data
from dct.policies.catalog import shipped_policies
from dct.policies.export import export_policy
from dct.registry import find_run, list_runs
from dct.report import build_report
from dct.sweep import create_sweep, open_sweep, run_sweep

REPO = Path(__file__).resolve().parents[1]
SWEEP = (
    f"name: lost\nbase: {REPO / 'recipes' / 'paper' / 'dct-marl.yaml'}\naxes: {{seed: [0]}}\n"
    "set: {sim.backend: numpy, sim.envs: 2, leader.window_steps: 50, train.total_steps: 400, train.warmup_steps: 64,"
    " train.batch_size: 32, record.checkpoint_every_steps: 200, eval.profiles: [i80_0400_veh2139], eval.splits: [],"
    " eval.seeds: [0]}\n"
)


def _metrics(run) -> dict:
    return json.loads((run.dir / "metrics.json").read_text())["metrics"]["string_stability"]["mean"]


def _runs(runs_dir: Path, kind: str) -> list[dict]:
    return [r for r in list_runs(runs_dir) if r.get("kind") == kind]


@pytest.mark.slow  # trains a tiny DCT-MARL for real, then sweeps twice (spawned cell processes)
def test_a_new_registry_evaluates_the_shipped_policies_instead_of_training(tmp_path):
    (tmp_path / "s.yaml").write_text(SWEEP)
    first = tmp_path / "first"
    state = run_sweep(create_sweep(tmp_path / "s.yaml", first), first, jobs=1)
    assert state.data["status"] == "done"
    train = find_run(first, state.groups["seed=0"]["train_run"])
    original = find_run(first, state.cells[0]["run"])

    shelf = tmp_path / "policies"  # what a session commits: the finished cell's policy, and an early one
    policy = export_policy(train, "lost-s0", first, to_dir=shelf)
    export_policy(train, "lost-s0-early", first, step=200, to_dir=tmp_path / "early")
    assert policy.meta["training"]["env_steps"] == 400 and policy.meta["training"]["wall_s"] > 0
    assert policy.meta["training"]["run_status"] == "done"
    steps, returns = reward_curve_data(train_summaries(train))
    shipped_steps, shipped_returns = policy.curve()
    assert steps.size and shipped_steps == steps.astype(int).tolist()
    np.testing.assert_allclose(np.array(shipped_returns, float), returns, atol=1e-4)

    # a new machine: no registry, only the shelf of policies
    second = tmp_path / "second"
    early = create_sweep(tmp_path / "s.yaml", second, trained_from=str(tmp_path / "early"))
    assert early.groups["seed=0"]["train_status"] == "pending"  # an earlier checkpoint is not the training
    again = create_sweep(tmp_path / "s.yaml", second, trained_from=str(shelf))
    group = again.groups["seed=0"]
    assert group["train_status"] == "done" and group["reused_from"] == "policy lost-s0" and group["train_run"] is None
    again = run_sweep(again, second, jobs=1)
    assert again.data["status"] == "done" and not _runs(second, "train")  # nothing trained
    (cell,) = again.cells
    reused = find_run(second, cell["run"])
    assert reused.info["tags"]["policy"] == "lost-s0" and reused.info["tags"]["sweep"] == again.id
    assert _metrics(reused) == pytest.approx(_metrics(original), rel=1e-6)  # the same policy on the same episodes

    md, _ = build_report([again.id], second, tmp_path / "out")
    budget = md[md.index("## Sweeps and budget"):]
    wall_min = policy.meta["training"]["wall_s"] / 60
    assert f"shipped policy `lost-s0`, 400 env steps, {wall_min:.1f} min of training, trained as run `{train.id}`" in budget
    curves = md[md.index("## Reward curves"):md.index("## Reward curves") + 2000]
    assert "| DCT-MARL | 1 |" in curves and (tmp_path / "out" / "reward_curves.png").stat().st_size > 1000
    (policy.folder / "curve.json").unlink()  # a policy shipped before curves were: said, not left blank
    md, _ = build_report([again.id], second, tmp_path / "out2")
    curves = md[md.index("## Reward curves"):md.index("## Velocity")]
    assert "| DCT-MARL |" not in curves and "ship no readable curve.json" in curves and "DCT-MARL (1 of 1)" in curves


def test_trained_from_policies_means_the_packages_own_and_a_path_must_exist(tmp_path):
    from dct.core.errors import RecipeError
    from dct.sweep.store import policies_to_reuse

    good, bad = policies_to_reuse("policies")
    assert [p.name for p in good] == [p.name for p in shipped_policies()] and bad == []
    assert policies_to_reuse("20261222-005453-paper-1m") is None and policies_to_reuse(None) is None
    with pytest.raises(RecipeError, match="no such folder of policies"):
        policies_to_reuse(str(tmp_path / "shelf"))


PAPER_300K = REPO / "recipes" / "sweeps" / "paper-300k.yaml"


def test_the_shipped_300k_policies_stand_in_for_every_group_and_a_chained_sweep_keeps_them(tmp_path):
    state = create_sweep(PAPER_300K, tmp_path / "runs", trained_from="policies")
    groups = state.groups.values()
    assert len(groups) == 12 and all(g["train_status"] == "done" and g["policy"]["name"].startswith("paper-300k-") for g in groups)
    assert all(g["policy"]["sha256"] == shipped[g["policy"]["name"]] for g in groups for shipped in [_shas()])
    # the robustness grid chained on that sweep evaluates the same policies, and trains nothing
    grid = create_sweep(REPO / "recipes" / "sweeps" / "robustness.yaml", tmp_path / "runs",
                        ["train.total_steps=300000"], trained_from=state.id)  # fmt: skip
    learners = {g["values"]["algo"]: g for g in grid.groups.values() if g["learning"]}
    assert set(learners) == {"dct-marl", "dec-marl", "leb-marl", "d3pg"}
    assert all(g["train_status"] == "done" and g["policy"]["name"] == f"paper-300k-{a}-s0" for a, g in learners.items())


def _shas() -> dict[str, str]:
    return {p.name: p.meta["sha256"] for p in shipped_policies()}


def test_an_unreadable_policy_is_skipped_and_a_swapped_one_refused(tmp_path):
    import shutil

    from dct.core.errors import PolicyError
    from dct.policies.catalog import locate_policy

    shelf = tmp_path / "shelf"
    original = next(p for p in shipped_policies() if p.name == "paper-300k-d3pg-s0")
    shutil.copytree(original.folder, shelf / original.name)
    (shelf / "broken").mkdir()
    (shelf / "broken" / "meta.json").write_text("{not json")
    state = create_sweep(PAPER_300K, tmp_path / "runs", trained_from=str(shelf))
    assert state.skipped_policies and state.skipped_policies[0].startswith("broken: ")
    linked = [g for g in state.groups.values() if g.get("policy")]
    assert [g["policy"]["name"] for g in linked] == ["paper-300k-d3pg-s0"]
    assert linked[0]["policy"]["folder"] == str(shelf / original.name)
    with pytest.raises(PolicyError, match="not the one recorded"):
        locate_policy(original.name, linked[0]["policy"]["folder"], sha256="0" * 64)


def test_a_ray_job_carries_its_policy_folder_to_the_node(tmp_path):
    from dct.policies.catalog import locate_policy
    from dct.sweep.home import RunsHome
    from dct.sweep.node import _with_local_policies

    policy = next(p for p in shipped_policies() if p.name == "paper-300k-d3pg-s0")
    job = {"kind": "eval", "recipe": {}, "policy": {"name": policy.name, "folder": str(policy.folder),
                                                    "sha256": policy.meta["sha256"]}}  # fmt: skip
    for ship in (True, False):
        payload = RunsHome(tmp_path / "sweep", tmp_path / "runs", ship=ship).payload(job)
        assert set(payload["inputs"]["policies"]["policy"]) == {"policy.pt", "meta.json", "resolved.yaml"}
    node_job = {**job, **_with_local_policies(job, payload["inputs"]["policies"], tmp_path / "node")}
    copy = locate_policy(policy.name, node_job["policy"]["folder"], node_job["policy"]["sha256"])
    assert copy.folder != policy.folder and copy.folder.is_relative_to(tmp_path / "node")
    assert (copy.folder / "policy.pt").read_bytes() == policy.weights_path.read_bytes()


@pytest.mark.slow  # three tiny DCT-MARL trainings, one through a sweep (a spawned cell process)
def test_a_shipped_training_state_continues_on_a_new_machine_exactly_as_resume_would(tmp_path, one_torch_thread):
    import torch

    from dct.core.recipe import recipe_from_dict
    from dct.loops.train import train
    from dct.record.checkpoint import load_checkpoint
    from dct.record.replay_buffer import drop_buffer

    (tmp_path / "s.yaml").write_text(SWEEP)
    here = tmp_path / "here"
    recipe = recipe_from_dict(create_sweep(tmp_path / "s.yaml", here).recipes("seed=0")[0])
    half = train(recipe, here, max_steps=200)  # a session ends mid-training
    point = export_policy(half, "lost-s0-half", here, to_dir=tmp_path / "shelf", with_state=True)
    assert point.has_state and point.meta["env_steps"] == 200 and (point.folder / "state.pt").is_file()
    # what the same machine would have done without the transitions it kept (a shipped state has none)
    drop_buffer(half.dir)
    whole = train(recipe, here, resume=half)
    assert whole.info["resumes"][-1]["buffer_rows"] == 0

    there = tmp_path / "there"  # a new machine: the shelf, no registry
    state = create_sweep(tmp_path / "s.yaml", there, trained_from=str(tmp_path / "shelf"))
    group = state.groups["seed=0"]
    assert group["train_status"] == "pending" and group["start_from"]["name"] == "lost-s0-half"
    state = run_sweep(state, there, jobs=1)
    assert state.data["status"] == "done"
    continued = find_run(there, state.groups["seed=0"]["train_run"])
    assert continued.info["started_from"]["name"] == "lost-s0-half" and continued.info["started_from"]["env_steps"] == 200
    (s_whole, a), (s_cont, b) = load_checkpoint(whole), load_checkpoint(continued)
    assert s_whole == s_cont == 400 and a["meta"]["updates"] == b["meta"]["updates"]
    flat_a, flat_b = _tensors(a["learner"]), _tensors(b["learner"])
    assert flat_a.keys() == flat_b.keys() and all(torch.equal(flat_a[k], flat_b[k]) for k in flat_a)

    # the continued run's policy carries the whole curve: the shipped half, then its own episodes
    final = export_policy(continued, "lost-s0", there, to_dir=tmp_path / "final")
    expected = reward_curve_data(train_summaries(whole))
    steps, returns = final.curve()
    assert steps == expected[0].astype(int).tolist()
    np.testing.assert_allclose(np.array(returns, float), expected[1], atol=1e-4)
    assert final.meta["training"]["started_from"]["name"] == "lost-s0-half"
    assert final.meta["training"]["env_steps"] == 400 and final.meta["training"]["updates"] == a["meta"]["updates"]
    from dct.report.curves import run_curve  # the report draws the same joined curve from the run itself

    np.testing.assert_array_equal(run_curve(continued)[0], expected[0])


def _tensors(tree, prefix: str = "") -> dict:
    """Every tensor of a nested state dict by its dotted path (optimiser states included)."""
    import torch

    if isinstance(tree, torch.Tensor):
        return {prefix: tree}
    if isinstance(tree, dict):
        return {k: v for key, sub in tree.items() for k, v in _tensors(sub, f"{prefix}.{key}").items()}
    if isinstance(tree, list | tuple):
        return {k: v for i, sub in enumerate(tree) for k, v in _tensors(sub, f"{prefix}[{i}]").items()}
    return {}


def test_a_sweep_written_with_flat_policy_fields_opens_with_one_policy_record(tmp_path):

    state = create_sweep(PAPER_300K, tmp_path / "runs", trained_from="policies")
    group, info = next(iter(state.groups.items()))
    ref = info["policy"]
    old = json.loads(state.path.read_text())
    old["groups"][group].update(policy=ref["name"], policy_dir=ref["folder"], policy_sha256=ref["sha256"])
    state.path.write_text(json.dumps(old))
    again = open_sweep(tmp_path / "runs", state.id)
    assert again.groups[group]["policy"] == ref and "policy_dir" not in again.groups[group]
