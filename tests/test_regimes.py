"""The regime suite: per-vehicle actuator lags, the regime recipes, the radio weight, the regimes sweep."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from dct.controllers.factory import make_controller
from dct.core.errors import RecipeError
from dct.core.recipe import recipe_from_dict
from dct.data.leaders import resolve_profile
from dct.loops.env import EpisodeSpec, VecPlatoonEnv

# sha256 of _trajectory_digest at the default platoon, computed by dct before platoon.tau_range_s existed:
# the field's default must leave every existing result bit-identical
DEFAULT_DIGEST = "5ffd03e1b62a9ff3769e79c46d06ba2cf33a56da2697adedeb70b0705a970aae"


def _recipe(**platoon):
    # degraded: acc pins the fallback the digest was recorded with (the kalman mode is the default since)
    return recipe_from_dict({"name": "t", "algo": {"name": "path-cacc", "degraded": "acc"}, "channel": {"model": "abstract"},
                             "platoon": {"radar": True, **platoon}})  # fmt: skip


def _run(recipe, steps=300):
    """(digest, env, positions) of PATH CACC over two NGSIM windows, safety filter on."""
    prof = resolve_profile("i80_0400_veh368", recipe.leader, 0.1)
    env = VecPlatoonEnv(recipe, n_envs=2, seed=7)
    obs = env.reset([EpisodeSpec(prof, 0), EpisodeSpec(prof, 15)])
    ctl = make_controller(recipe)
    ctl.reset(2, env.N)
    h = hashlib.sha256()
    positions = []
    for _ in range(steps):
        u, adj = ctl.act(obs)
        res = env.step(u, adj)
        for name in ("position_m", "speed_mps", "accel_mps2", "command_mps2", "safety_delta_mps2"):
            h.update(np.ascontiguousarray(getattr(res.arrays, name)).tobytes())
        positions.append(res.arrays.position_m)
        obs = res.obs
    return h.hexdigest(), env, np.stack(positions)


def test_default_platoon_reproduces_the_trajectory_of_dct_before_per_vehicle_lags():
    assert _run(_recipe())[0] == DEFAULT_DIGEST


def test_a_degenerate_lag_range_is_the_scalar_lag_bit_for_bit():
    # uniform(0.8, 0.8) is exactly 0.8: array and scalar lags must then take the same arithmetic path
    assert _run(_recipe(tau_range_s=[0.8, 0.8]))[0] == _run(_recipe(tau_s=0.8))[0]


def test_lags_are_drawn_per_vehicle_within_the_range_and_held_for_the_episode():
    recipe = _recipe(tau_range_s=[0.2, 0.8])
    digest, env, positions = _run(recipe, steps=50)
    first = env.tau_s.copy()
    assert first.shape == (2, 6)
    assert np.all((first >= 0.2) & (first <= 0.8))
    assert np.unique(first[:, 1:]).size == 10  # every follower its own lag
    prof = resolve_profile("i80_0400_veh368", recipe.leader, 0.1)
    for _ in range(20):
        env.step(np.zeros((2, 5)))
    np.testing.assert_array_equal(env.tau_s, first)  # fixed within the episode
    env.reset([EpisodeSpec(prof, 0), EpisodeSpec(prof, 0)], env_mask=np.array([True, False]))
    assert not np.array_equal(env.tau_s[0], first[0]) and np.array_equal(env.tau_s[1], first[1])
    # the same seed draws the same lags (the weight's two channels drive the same platoons)
    assert _run(recipe, steps=50)[0] == digest
    assert digest != _run(_recipe(), steps=50)[0]


def test_per_vehicle_lag_changes_the_response_of_each_vehicle():
    from dct.platoon.dynamics import step_vehicles

    cfg = _recipe().platoon
    tau = np.array([0.2, 0.8])
    _, _, accel = step_vehicles(np.zeros(2), np.full(2, 10.0), np.zeros(2), np.full(2, 1.0), cfg, tau)
    np.testing.assert_allclose(accel, [0.1 / 0.2, 0.1 / 0.8])


@pytest.mark.parametrize(("bad", "why"), [([0.8, 0.2], "low <= high"), ([0.05, 0.8], "at least platoon.dt_s")])
def test_lag_range_is_validated(bad, why):
    with pytest.raises(RecipeError, match=why):
        _recipe(tau_range_s=bad)


# --------------------------------------------------------------------------- sweep: regimes, algo_set, exclude
def _write(path, text):
    path.write_text(text)
    return path


def test_regime_axis_makes_each_regime_recipe_the_cells_base_and_algo_set_and_exclude_apply(tmp_path):
    from dct.sweep import cell_recipes, expand_cells, load_sweep_file

    _write(tmp_path / "a.yaml", "name: a\nalgo: {name: acc}\nplatoon: {headway_s: 0.5}\n")
    _write(tmp_path / "b.yaml", "name: b\nalgo: {name: acc}\nplatoon: {n_vehicles: 11}\n")
    sweep = _write(tmp_path / "s.yaml", "name: s\nbase: a.yaml\nregimes: {short: a.yaml, long: b.yaml}\n"
                   "algo_files: {d3pg-100k: {name: d3pg}}\n"
                   "axes:\n  regime: [short, long]\n  seed: [0, 1]\n  algo: [dwoc, d3pg-100k]\n"
                   "set: {train.total_steps: 300}\nalgo_set: {d3pg-100k: {train.total_steps: 100}}\n"
                   "exclude: [{algo: [d3pg-100k], seed: [1]}]\n")  # fmt: skip
    spec, base, _ = load_sweep_file(sweep)
    cells = expand_cells(spec)
    assert [c.key for c in cells] == [
        "regime=short,seed=0,algo=dwoc", "regime=short,seed=0,algo=d3pg-100k", "regime=short,seed=1,algo=dwoc",
        "regime=long,seed=0,algo=dwoc", "regime=long,seed=0,algo=d3pg-100k", "regime=long,seed=1,algo=dwoc"]
    recipes = {c.key: recipe_from_dict(cell_recipes(spec, base, c)[0]) for c in cells}
    long_d3pg = recipes["regime=long,seed=0,algo=d3pg-100k"]
    assert long_d3pg.platoon.n_vehicles == 11 and long_d3pg.platoon.headway_s == 1.0
    assert long_d3pg.algo.name == "d3pg" and long_d3pg.train.total_steps == 100
    assert long_d3pg.name == "s-long-d3pg-100k"
    short = recipes["regime=short,seed=1,algo=dwoc"]
    assert short.platoon.headway_s == 0.5 and short.train.total_steps == 300 and short.seed == 1
    assert "regime" not in cell_recipes(spec, base, cells[0])[0]  # the axis is not a recipe field


@pytest.mark.parametrize(("extra", "needle"), [
    ("axes: {regime: [nope]}\n", "not in regimes"),
    ("axes: {seed: [0]}\n", "add one to axes"),
    ("axes: {regime: [short], algo: [acc]}\nalgo_set: {dwoc: {train.total_steps: 1}}\n", "not a value of the algo"),
    ("axes: {regime: [short], algo: [acc]}\nexclude: [{seed: [1]}]\n", "not an axis"),
])  # fmt: skip
def test_bad_regime_sweeps_are_refused(tmp_path, extra, needle):
    from dct.sweep import load_sweep_file

    _write(tmp_path / "a.yaml", "name: a\nalgo: {name: acc}\n")
    sweep = _write(tmp_path / "s.yaml", "name: s\nbase: a.yaml\nregimes: {short: a.yaml}\n" + extra)
    with pytest.raises(RecipeError, match=needle):
        load_sweep_file(sweep)


def test_regimes_sweep_names_every_regime_recipe_and_labels_the_lower_budgets():
    from pathlib import Path

    from dct.sweep import cell_recipes, expand_cells, load_sweep_file

    repo = Path(__file__).resolve().parents[1]
    spec, base, _ = load_sweep_file(repo / "recipes" / "sweeps" / "regimes.yaml")
    assert set(spec.regimes) == {p.stem for p in (repo / "recipes" / "regimes").glob("*.yaml")}
    budgets = {}
    for cell in expand_cells(spec):
        if cell.values["regime"] != "platoon-20":
            continue
        r = recipe_from_dict(cell_recipes(spec, base, cell)[0])
        assert r.platoon.n_vehicles == 21 and r.eval.splits == ["test"]
        budgets.setdefault(cell.values["algo"], set()).add((r.train.total_steps, r.seed))
    assert budgets["dct-marl-residual"] == {(300_000, s) for s in (0, 1, 2)}
    assert budgets["dec-marl"] == {(300_000, s) for s in (0, 1, 2)}
    assert budgets["leb-marl-100k"] == {(100_000, 0)} and budgets["d3pg-100k"] == {(100_000, 0)}
    assert budgets["dct-marl-residual-lqr"] == {(300_000, s) for s in (0, 1, 2)}
    # every evaluation-only method at seeds 0-2, the oracles too (the seed draws the initial gaps)
    for algo in ("oracle-preview", "oracle-lqr", "lqr-cacc", "dmpc-cacc", "lqr-cacc-tuned", "dmpc-cacc-tuned",
                 "dcacc-tuned", "path-cacc-tuned"):
        assert {seed for _, seed in budgets[algo]} == {0, 1, 2}, algo
    lqr_residual = next(recipe_from_dict(cell_recipes(spec, base, c)[0]) for c in expand_cells(spec)
                        if c.values["algo"] == "dct-marl-residual-lqr")  # fmt: skip
    assert lqr_residual.algo.residual.base.name == "lqr-cacc" and lqr_residual.is_learning
    # the recommended DCT-MARL's algo section: the kalman base, the correction bounded to +-0.3 m/s^2
    assert lqr_residual.algo.residual.base.degraded == "kalman" and lqr_residual.algo.residual.range_mps2 == 0.3


def test_sweep_dry_run_lists_cells_and_writes_nothing(tmp_path):
    from tests.helpers import run_cli

    _write(tmp_path / "a.yaml", "name: a\nalgo: {name: acc}\n")
    sweep = _write(tmp_path / "s.yaml", "name: s\nbase: a.yaml\nregimes: {short: a.yaml}\n"
                   "axes: {regime: [short], algo: [acc, dwoc]}\n")  # fmt: skip
    result = run_cli("sweep", sweep, "--dry-run", "--runs-dir", tmp_path / "runs")
    assert result.exit_code == 0, result.output
    assert "2 cell(s)" in result.output and "regime=short,algo=dwoc" in result.output
    assert not (tmp_path / "runs").exists()


# --------------------------------------------------------------------------- radio weight
REPO = __import__("pathlib").Path(__file__).resolve().parents[1]
WEIGHTS = REPO / "docs" / "results" / "regimes" / "weights.json"


def _recorded() -> dict:
    import json

    return json.loads(WEIGHTS.read_text())


def test_recorded_weights_follow_from_their_episodes_and_the_headers_quote_them():
    from dct.loops.radio_weight import WEIGHT_TARGET, mean_s_of

    recorded = _recorded()
    folder = REPO / "recipes" / "regimes"
    files = {p.stem: p for p in folder.glob("*.yaml")} | {f"tuned/{p.stem}": p for p in folder.glob("tuned/*.yaml")}
    assert set(recorded) == set(files)
    for name, w in recorded.items():
        derived = mean_s_of(w["regime"]["per_episode"]) / mean_s_of(w["perfect"]["per_episode"])
        assert derived == pytest.approx(w["weight"], rel=1e-12), name
        assert w["regime"]["episodes"] == 42 and w["perfect"]["per_episode"].keys() == w["regime"]["per_episode"].keys()
        assert f"# Radio weight: {w['weight']:.3f} = S {w['regime']['mean_s']:.4f}" in files[name].read_text(), name
    regimes = [w for name, w in recorded.items() if not name.startswith("tuned/")]
    assert sum(w["weight"] >= WEIGHT_TARGET for w in regimes) >= 3


def test_one_regimes_weight_is_reproduced_from_its_recipe_on_one_chunk_of_the_test_split():
    from dct.core.recipe import load_recipe
    from dct.data.splits import split_profiles
    from dct.loops.radio_weight import CHUNK_EPISODES, mean_s_of, radio_weight

    recorded = _recorded()["headway-0.3"]
    chunk = list(split_profiles("test"))[:CHUNK_EPISODES]  # the chunk the full weight drove these in
    w = radio_weight(load_recipe(REPO / "recipes" / "regimes" / "headway-0.3.yaml"), chunk)
    for side in ("regime", "perfect"):
        want = {k: v for k, v in recorded[side]["per_episode"].items() if k.split("@")[0] in chunk}
        got = getattr(w, side).per_episode
        assert got.keys() == want.keys()
        for key in want:
            np.testing.assert_allclose(got[key], want[key], rtol=0.05)
    subset = mean_s_of({k: v for k, v in recorded["regime"]["per_episode"].items() if k.split("@")[0] in chunk})
    subset /= mean_s_of({k: v for k, v in recorded["perfect"]["per_episode"].items() if k.split("@")[0] in chunk})
    assert w.weight == pytest.approx(subset, rel=0.05)


def test_record_weight_replaces_the_header_line_and_the_header_leaves_it_out():
    from dct.loops.radio_weight import ChannelScore, RadioWeight, recipe_header, record_weight

    score = lambda s: ChannelScore(s, [s], 0, 42, {})  # noqa: E731
    w = RadioWeight("r", "path-cacc", score(0.5), score(0.25), [], [0])
    text = "# What it stresses.\n# Radio weight: not measured yet\nname: r\n"
    out = record_weight(text, w)
    assert out.splitlines()[1].startswith("# Radio weight: 2.000 = S 0.5000 / 0.2500") and out.endswith("name: r\n")
    assert record_weight(out, w) == out
    assert recipe_header(out) == "What it stresses."
    assert record_weight("# only\nname: r\n", w).splitlines()[1].startswith("# Radio weight: 2.000")


def test_dct_regimes_weigh_writes_json_and_refuses_a_page_of_a_subset(tmp_path):
    import json

    from tests.helpers import run_cli

    recipe = REPO / "recipes" / "regimes" / "burst-2s.yaml"
    out = tmp_path / "w.json"
    res = run_cli("regimes", "weigh", recipe, "--profiles", "i80_0400_veh2139", "--set", "leader.window_steps=60",
                  "--json", out)  # fmt: skip
    assert res.exit_code == 0, res.output
    w = json.loads(out.read_text())["burst-2s"]
    assert w["regime"]["episodes"] == 1 and list(w["regime"]["per_episode"]) == ["i80_0400_veh2139@0"]
    assert w["weight"] == pytest.approx(w["regime"]["mean_s"] / w["perfect"]["mean_s"])
    refused = run_cli("regimes", "weigh", recipe, "--profiles", "i80_0400_veh2139", "--page", tmp_path / "p.md")
    assert refused.exit_code == 2 and not (tmp_path / "p.md").exists()
    learner = run_cli("regimes", "weigh", recipe, "--set", "algo=dct-marl", "--profiles", "i80_0400_veh2139")
    assert learner.exit_code == 2 and "classical controller" in learner.output


def test_every_regime_recipe_checks_and_says_what_it_stresses_and_the_long_platoon_fits_sumo():
    from dct.core.recipe import load_recipe
    from dct.loops.radio_weight import recipe_header
    from dct.loops.validate import check_recipe

    files = sorted((REPO / "recipes" / "regimes").glob("*.yaml")) + sorted((REPO / "recipes" / "regimes").glob("tuned/*.yaml"))
    assert len(files) >= 12
    for f in files:
        recipe = load_recipe(f)
        check_recipe(recipe)
        assert recipe.algo.name == "path-cacc" and recipe.eval.splits == ["test"], f.name
        assert len(recipe_header(f.read_text())) > 100, f.name
    long = load_recipe(REPO / "recipes" / "regimes" / "platoon-20.yaml", ["sim.backend=sumo", "algo=dct-marl"])
    assert long.n_agents == 20 and long.channel.model == "cv2x"
    assert any("holds every profile" in note for note in check_recipe(long))  # training pool and eval leaders
