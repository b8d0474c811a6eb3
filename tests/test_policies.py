"""Shipped policies: `dct policies`, `dct policies export` -> `dct eval --policy` round trip, bad inputs."""

import fnmatch
import io
import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch

from dct.core.errors import RecipeError
from dct.policies.bundle import META_FILE, WEIGHTS_FILE, read_policy
from dct.policies.catalog import shipped_policies, shipped_root
from dct.record.reader import read_run_logs
from dct.registry import find_run, list_runs
from tests.test_cli import dct

QUICKSTART = "quickstart-dct-marl-s0"
ONE_EPISODE = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.splits=[]", "--set", "eval.seeds=[0]",
               "--set", "leader.window_steps=100"]  # fmt: skip
TINY_TRAIN = [
    "--set", "train.warmup_steps=64", "--set", "train.batch_size=32", "--set", "sim.envs=2",
    "--set", "leader.window_steps=50", "--set", "record.checkpoint_every_steps=100",
    "--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.splits=[]", "--set", "leader.synthetic.count=2",
    "--set", "algo.hidden=32",
]  # fmt: skip


def _only_run(runs_dir: Path, kind: str):
    rows = list_runs(runs_dir, kind=kind)
    assert len(rows) == 1, rows
    return find_run(runs_dir, rows[0]["id"])


def test_a_shipped_policy_evaluates_one_episode_into_a_real_eval_run(runs_dir):
    res = dct("eval", "--policy", QUICKSTART, *ONE_EPISODE, "-q")
    run = _only_run(runs_dir, "eval")
    assert run.id in res.output and QUICKSTART in res.output
    assert run.info["status"] == "done" and run.info["checkpoint"] == 100_000
    assert run.info["tags"] == {"policy": QUICKSTART, "source_run": read_policy(shipped_root() / QUICKSTART).meta["source_run"]}
    metrics = json.loads((run.dir / "metrics.json").read_text())
    assert metrics["episodes"] == 1 and metrics["collided_episodes"] == 0
    s_i = metrics["metrics"]["string_stability"]["mean"]
    assert len(s_i) == 5 and all(np.isfinite(s_i))
    log = read_run_logs(run.dir)
    assert len(log.topic("/train/episode")) == 1 and log.messages.get("/comm/adjacency")  # every step recorded


def test_a_shipped_policy_runs_on_the_users_recipe_and_leader_csv(runs_dir, tmp_path):
    t_s = np.arange(0, 30, 0.1)
    speed = 12 + 3 * np.sin(t_s / 4)
    csv = tmp_path / "my_leader.csv"
    csv.write_text("t_s,speed_mps,accel_mps2\n" + "".join(
        f"{t:.1f},{v:.4f},{a:.4f}\n" for t, v, a in zip(t_s, speed, np.gradient(speed, 0.1), strict=True)))
    dct("eval", "--policy", QUICKSTART, "recipes/quickstart.yaml", "--set", f"eval.profiles=[{csv}]",
        "--set", "eval.splits=[]", "--set", "leader.window_steps=200", "--set", "channel.model=ideal", "-q")
    run = _only_run(runs_dir, "eval")
    metrics = json.loads((run.dir / "metrics.json").read_text())
    assert [ep["profile"] for ep in metrics["per_episode"]] == ["my_leader"]
    assert run.info["tags"]["policy"] == QUICKSTART and "channel:\n  model: ideal" in (run.dir / "resolved.yaml").read_text()


def test_the_listing_shows_every_shipped_policy_and_its_files_match_meta():
    policies = shipped_policies()
    assert QUICKSTART in [p.name for p in policies]
    for p in policies:
        data = p.weights_path.read_bytes()
        assert len(data) < 1_000_000
        nets = torch.load(io.BytesIO(data), weights_only=True)["nets"]
        assert set(nets) == set(p.meta["nets"]) and not {"critic", "opt_actor", "buffer_rng"} & set(nets)
    rows = json.loads(dct("policies", "--json").output)
    assert [r["name"] for r in rows] == [p.name for p in policies]
    quick = next(r for r in rows if r["name"] == QUICKSTART)
    assert (quick["method"], quick["seed"], quick["env_steps"]) == ("dct-marl", 0, 100_000)
    out = dct("policies").output
    assert QUICKSTART in out and f"{quick['eval']['mean_string_stability']:.3f}" in out


def test_every_shipped_file_is_package_data():
    patterns = tomllib.loads(Path("pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["dct.data"]
    files = [f.relative_to(shipped_root().parent).as_posix() for f in shipped_root().rglob("*") if f.is_file()]
    assert files and all(any(fnmatch.fnmatch(f, pat) for pat in patterns) for f in files), files


@pytest.mark.slow
def test_the_shipped_headline_is_what_eval_policy_gives(runs_dir):
    """meta.json's numbers are the ones a newcomer reproduces with `dct eval --policy NAME`."""
    meta = read_policy(shipped_root() / QUICKSTART).meta
    dct("eval", "--policy", QUICKSTART, "-q")
    # the headline was measured through torch; eval acts in numpy, equal to float32 round-off (~1e-8 relative)
    metrics = json.loads((_only_run(runs_dir, "eval").dir / "metrics.json").read_text())
    assert metrics["metrics"]["string_stability"]["mean"] == pytest.approx(meta["eval"]["string_stability"], rel=1e-6)
    test = metrics["splits"]["test"]["metrics"]["string_stability"]["mean"]
    assert test == pytest.approx(meta["eval"]["test"]["string_stability"], rel=1e-6)


@pytest.mark.parametrize("algo", ["dct-marl", *(pytest.param(a, marks=pytest.mark.slow)
                                                for a in ("dec-marl", "leb-marl", "d3pg"))])  # fmt: skip
def test_export_then_load_acts_as_the_source_runs_restored_learner(runs_dir, tmp_path, algo, one_torch_thread):
    from dct.controllers.factory import load_policy_controller
    from dct.data.leaders import resolve_profile
    from dct.loops.env import EpisodeSpec, VecPlatoonEnv
    from dct.policies.catalog import find_policy
    from dct.policies.export import run_recipe
    from dct.policies.load import load_shipped_controller, policy_recipe

    dct("train", "recipes/quickstart.yaml", *TINY_TRAIN, "--set", f"algo.name={algo}", "--max-steps", "200", "-q")
    train = _only_run(runs_dir, "train")
    res = dct("policies", "export", train.id[:15], "--name", "mine", "--to", str(tmp_path), "--checkpoint", "100")
    assert "no eval of it found" in res.output
    folder = tmp_path / "mine"
    policy = read_policy(folder)
    assert (policy.meta["method"], policy.meta["env_steps"], policy.meta["source_run"]) == (algo, 100, train.id)
    nets = torch.load(folder / WEIGHTS_FILE, weights_only=True)["nets"]
    assert set(nets) == ({"actor", "prior"} if algo in ("dct-marl", "leb-marl") else {"actor"})

    recipe = run_recipe(train)
    source = load_policy_controller(train, recipe, 100)
    shipped = load_shipped_controller(find_policy(str(folder)), policy_recipe(policy)[0])
    assert shipped.checkpoint_step == 100
    profile = resolve_profile("i80_0400_veh2139", recipe.leader, recipe.platoon.dt_s)
    env = VecPlatoonEnv(recipe, n_envs=2, seed=3)
    obs = env.reset([EpisodeSpec(profile, offset=o, seed=0) for o in (0, 40)])
    for c in (source, shipped):
        c.reset(env.E, env.N)
    for _ in range(20):  # observations with delays, losses and a moving platoon
        (u_src, adj_src), (u, adj) = source.act(obs), shipped.act(obs)
        np.testing.assert_array_equal(u, u_src)
        np.testing.assert_array_equal(adj, adj_src)
        obs = env.step(u, adj).obs
    env.close()
    # the other checkpoint differs: the comparison above can fail
    other = load_policy_controller(train, recipe, 200)
    assert any(not torch.equal(a, b) for a, b in zip(other.learner.actor.state_dict().values(),
                                                      shipped.learner.actor.state_dict().values(), strict=True))


@pytest.mark.slow
def test_export_records_the_source_runs_own_eval_headline(runs_dir, tmp_path):
    dct("train", "recipes/quickstart.yaml", *TINY_TRAIN, "--max-steps", "100", "-q")
    train = _only_run(runs_dir, "train")
    dct("eval", "--run", train.id, "--set", "eval.seeds=[1]", "-q")  # another eval set: not the headline
    dct("policies", "export", train.id, "--name", "p", "--to", str(tmp_path))
    assert read_policy(tmp_path / "p").meta["eval"] is None
    dct("eval", "--run", train.id, "-q")
    own = list_runs(runs_dir, kind="eval")[0]
    dct("policies", "export", train.id, "--name", "p", "--to", str(tmp_path), code=2)  # exists
    dct("policies", "export", train.id, "--name", "p", "--to", str(tmp_path), "--force")
    ev = read_policy(tmp_path / "p").meta["eval"]
    metrics = json.loads((runs_dir / own["id"] / "metrics.json").read_text())
    assert ev["eval_run"] == own["id"] and ev["string_stability"] == metrics["metrics"]["string_stability"]["mean"]
    assert ev["mean_string_stability"] == pytest.approx(np.mean(ev["string_stability"]))
    # the shipped folder evaluates again into the same numbers
    dct("eval", "--policy", str(tmp_path / "p"), "-q")
    again = json.loads((runs_dir / list_runs(runs_dir, kind="eval")[0]["id"] / "metrics.json").read_text())
    assert again["metrics"]["string_stability"]["mean"] == pytest.approx(ev["string_stability"], rel=1e-9)


def _refused(runs_dir, *args, match: str):
    res = dct(*args, code=2)
    assert match in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1, res.output  # one line
    assert not runs_dir.exists() or not list_runs(runs_dir, kind="eval")  # nothing half-written
    return res


def test_bad_policies_and_incompatible_recipes_are_one_line_exit_2(runs_dir, tmp_path):
    res = _refused(runs_dir, "eval", "--policy", "nope", match="no policy named 'nope'")
    assert QUICKSTART in res.output  # the known ones are listed
    for overrides, field in ((["--set", "platoon.n_vehicles=8"], "platoon.n_vehicles: 6 vs 8"),
                             (["--set", "algo=path-cacc"], "algo.name: 'dct-marl' vs 'path-cacc'"),
                             (["--set", "algo.keys=3"], "algo.keys: 2 vs 3"),
                             (["--set", "channel.max_age_ms=300"], "channel.max_age_ms"),
                             (["recipes/paper/dct-marl.yaml"], "platoon.radar: True vs False")):  # fmt: skip
        _refused(runs_dir, "eval", "--policy", QUICKSTART, *overrides, match=field)
    _refused(runs_dir, "eval", "--policy", QUICKSTART, "--run", "x", match="no --run or --checkpoint")

    damaged = tmp_path / "damaged"
    shutil.copytree(shipped_root() / QUICKSTART, damaged)
    data = bytearray((damaged / WEIGHTS_FILE).read_bytes())
    data[-100] ^= 0xFF
    (damaged / WEIGHTS_FILE).write_bytes(bytes(data))
    _refused(runs_dir, "eval", "--policy", str(damaged), *ONE_EPISODE, match="does not match the sha256")
    (damaged / META_FILE).write_text("{")
    _refused(runs_dir, "eval", "--policy", str(damaged), match="is not JSON")


def test_export_refuses_eval_runs_bad_names_and_unknown_runs(runs_dir, tmp_path):
    dct("eval", "recipes/demo/path-cacc.yaml", *ONE_EPISODE, "-q")
    ev, out = _only_run(runs_dir, "eval"), tmp_path / "out"
    assert "is an eval run" in dct("policies", "export", ev.id, "--name", "x", "--to", str(out), code=2).output
    assert "use letters" in dct("policies", "export", ev.id, "--name", "../x", "--to", str(out), code=2).output
    assert "no run matches" in dct("policies", "export", "zzz", "--name", "x", "--to", str(out), code=2).output
    assert not out.exists()
    assert "0 shipped policies" in dct("policies", "--dir", str(out)).output


def test_the_demo_prefers_a_shipped_paper_policy_and_prints_both_headlines(runs_dir, tmp_path, monkeypatch, capsys):
    from dct.cli import demo

    shutil.copytree(shipped_root() / QUICKSTART, tmp_path / QUICKSTART)
    monkeypatch.setattr("dct.policies.catalog.shipped_root", lambda: tmp_path)
    assert demo.demo_policy() == QUICKSTART  # no paper policy shipped: the quickstart one
    paper = tmp_path / "paper-dct-marl-s0"
    shutil.copytree(tmp_path / QUICKSTART, paper)
    meta = json.loads((paper / META_FILE).read_text())
    (paper / META_FILE).write_text(json.dumps({**meta, "name": paper.name, "recipe": "paper-dct-marl"}))
    assert demo.demo_policy() == paper.name
    for seed in (1, 0):  # the recommended DCT-MARL family's first seed, before any other policy
        preferred = tmp_path / f"blackout-dct-s{seed}"
        shutil.copytree(tmp_path / QUICKSTART, preferred)
        (preferred / META_FILE).write_text(json.dumps({**meta, "name": preferred.name, "recipe": "blackout-dct"}))
    assert demo.demo_policy() == paper.name  # shipped but not recommended: not preferred
    (tmp_path / "recommended.yaml").write_text("dct-marl: blackout-dct\n")
    assert demo.demo_policy() == "blackout-dct-s0"
    (tmp_path / "recommended.yaml").unlink()
    for seed in (1, 0):
        shutil.rmtree(tmp_path / f"blackout-dct-s{seed}")

    dct("eval", "--policy", QUICKSTART, *ONE_EPISODE, "-q")
    learned = _only_run(runs_dir, "eval").id
    shipped = demo.shipped_beside(learned, runs_dir, QUICKSTART, baseline=learned)  # any eval run as the baseline
    out = capsys.readouterr().out
    assert learned in out and shipped in out and out.count("on training profiles") == 4
    assert f"PATH CACC c1 = 0 on the same recipe ({learned})" in out
    assert json.loads((runs_dir / shipped / "metrics.json").read_text())["episodes"] == 6


# --------------------------------------------------------------------------- recommended policies
def _family_seeds(family: str) -> list[int]:
    """The seeds of a shipped policy family, from the package's folder names."""
    return sorted(int(d.name.rsplit("-s", 1)[1]) for d in shipped_root().iterdir()
                  if d.is_dir() and d.name.rsplit("-s", 1)[0] == family)


def test_each_recommended_family_is_shipped_and_a_method_name_resolves_to_every_seed_of_it():
    from dct.methods import METHODS, proposed_method
    from dct.policies.catalog import recommended, recommended_policies, resolve_policies

    families = recommended()
    assert set(families) == {m.name for m in METHODS.values() if m.learns}  # one per learning method
    chosen = recommended_policies()
    proposed = proposed_method().name
    seeds = _family_seeds(families[proposed])
    assert len(seeds) >= 2  # seed-level intervals need several
    assert [p.name for p in resolve_policies(proposed)] == [f"{families[proposed]}-s{s}" for s in seeds]
    assert [p.name for p in resolve_policies(proposed)] == [p.name for p in chosen[proposed]]
    for method, members in chosen.items():
        assert members and {p.meta["method"] for p in members} == {method}
    assert [p.name for p in resolve_policies(QUICKSTART)] == [QUICKSTART]  # a policy's own name is itself


def test_dct_policies_marks_the_recommended_families_and_says_what_they_resolve_to():
    from dct.methods import V2V_ONLY, V2V_RADAR_BASE, proposed_method
    from dct.policies.catalog import recommended

    proposed, family = proposed_method().name, recommended()[proposed_method().name]
    rows = {r["name"]: r for r in json.loads(dct("policies", "--json").output)}
    members = [f"{family}-s{s}" for s in _family_seeds(family)]
    assert {n for n, r in rows.items() if r["recommended_for"] == proposed} == set(members)
    assert rows[QUICKSTART]["recommended_for"] is None and rows[QUICKSTART]["sensors"] == "radar + V2V"
    assert rows["paper-1m-dct-marl-s0"]["sensors"] == V2V_ONLY  # the paper's learners have no radar
    assert rows["paper-dct-s0"]["sensors"] == V2V_RADAR_BASE  # a residual policy: its base reads the radar
    assert rows["blackout-dct-s0"]["sensors"] == "radar + V2V"  # platoon.radar: the network reads it too
    out = dct("policies").output
    assert f"dct eval --policy {proposed} runs {family} ({len(members)} seeds: {', '.join(members)})" in out
    assert "V2V only" in out and "paper-faithful learners have no radar" in out


def test_eval_policy_method_evaluates_every_seed_of_its_recommended_family(runs_dir):
    from dct.methods import proposed_method
    from dct.policies.catalog import recommended

    proposed = proposed_method().name
    family = recommended()[proposed]
    res = dct("eval", "--policy", proposed, *ONE_EPISODE)
    runs = [find_run(runs_dir, r["id"]) for r in list_runs(runs_dir, kind="eval")]
    assert sorted(r.info["tags"]["policy"] for r in runs) == [f"{family}-s{s}" for s in _family_seeds(family)]
    assert all(r.id in res.output for r in runs) and "mean over seeds" in res.output
    s_i = [np.mean(json.loads((r.dir / "metrics.json").read_text())["metrics"]["string_stability"]["mean"])
           for r in sorted(runs, key=lambda r: r.info["tags"]["policy"])]
    assert f"{np.mean(s_i):.4f}" in res.output  # the seeds' mean of the all-CAV S_i


def test_a_blackout_trained_policy_evaluates_on_windows_shorter_than_its_training_onsets():
    """Evaluation never draws blackout windows: a short eval window is not refused for the training mix,
    and the policy's recipe reaches the evaluation as it is (its mix included), on its own or the user's."""
    from dct.loops.validate import check_recipe, check_training
    from dct.policies.catalog import find_policy
    from dct.policies.load import policy_recipe

    policy = find_policy("blackout-dct-s0")
    own, _ = policy_recipe(policy)
    assert own.train.blackout.fraction > 0 and own.train.blackout.onset_s[1] > 10.0  # onsets past a 10 s window
    for source in (None, Path("recipes/blackout/paper-dct-blackout.yaml")):
        short, _ = policy_recipe(policy, source, ["leader.window_steps=100"])
        assert short.leader.window_steps == 100 and short.train.blackout == own.train.blackout
        check_recipe(short)  # what `dct eval --policy` checks
        with pytest.raises(RecipeError, match="train.blackout.onset_s: high"):
            check_training(short)  # training it on 10 s episodes is what is refused


def test_a_bad_recommendation_is_one_line_exit_2(runs_dir, tmp_path):
    from dct.core.errors import PolicyError
    from dct.methods import proposed_method
    from dct.policies.catalog import RECOMMENDED_FILE, resolve_policies

    shutil.copytree(shipped_root() / QUICKSTART, tmp_path / QUICKSTART)
    proposed = proposed_method().name
    with pytest.raises(PolicyError, match="has no recommended shipped policy"):
        resolve_policies(proposed, tmp_path)  # the folder recommends nothing
    for text, match in ((f"{proposed}: nope\n", "no shipped policy nope"), ("acc: x\n", "'acc' is not a learning method"),
                        (f"{proposed}: [1]\n", "the recommended family is a policy name")):  # fmt: skip
        (tmp_path / RECOMMENDED_FILE).write_text(text)
        out = dct("policies", "--dir", str(tmp_path), code=2).output
        assert len(out.strip().splitlines()) == 1 and match in out, out
    (tmp_path / RECOMMENDED_FILE).write_text(f"{proposed}: {QUICKSTART}\n")
    assert [p.name for p in resolve_policies(proposed, tmp_path)] == [QUICKSTART]  # a family may be one policy


def test_yardsticks_policy_method_is_one_contender_per_seed_of_its_recommended_family():
    from dct.core.recipe import load_recipe
    from dct.loops.yardsticks import contenders
    from dct.methods import proposed_method
    from dct.policies.catalog import recommended

    proposed = proposed_method().name
    family = recommended()[proposed]
    items = contenders(load_recipe("recipes/paper/path-cacc.yaml"), [], [proposed])
    assert [c.policy for c in items if c.policy] == [f"{family}-s{s}" for s in _family_seeds(family)]  # one row, seed-level CIs
