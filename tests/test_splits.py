"""The bundled test split: disjoint from training, evaluated apart, refused by training."""

from __future__ import annotations

import numpy as np
import pytest

from dct.analysis.compare import extra_splits, split_view
from dct.analysis.metrics import run_metrics
from dct.core.errors import RecipeError
from dct.core.recipe import LeaderConfig
from dct.data import splits
from dct.data.leaders import bundled_profiles, resolve_profile
from dct.data.splits import TEST_WINDOW_STEPS
from dct.loops.evaluate import eval_batches, total_eval_steps
from dct.loops.train import train
from dct.registry import list_runs
from tests.helpers import make_recipe
from tests.test_metrics import make_trace


def test_the_test_split_holds_42_leaders_none_of_them_in_training_and_each_long_enough():
    test, train_split = splits.split_profiles("test"), splits.split_profiles("train")
    assert len(test) == 42 and len(train_split) == 6 and not set(test) & set(train_split)
    assert list(train_split) == bundled_profiles()
    for name in test:
        assert resolve_profile(name, LeaderConfig(), 0.1).max_offset(TEST_WINDOW_STEPS) >= 0


def test_split_of_knows_bundled_names_and_copies_of_their_files():
    assert splits.split_of("i80_0400_veh2139") == "train"
    assert splits.split_of("i80_0400_veh1165") == "test"
    assert splits.split_of("/anywhere/i80_0400_veh1165.csv") == "test"
    assert splits.split_of("my_leader.csv") == splits.split_of(None) == "custom"


def test_eval_runs_the_test_split_in_batches_of_its_own_window():
    recipe = make_recipe(eval={"profiles": ["i80_0400_veh2139", "i80_0400_veh232"], "splits": ["test"], "seeds": [0, 1]})
    batches = eval_batches(recipe)
    assert [(b.seed, b.window_steps, len(b.specs)) for b in batches] == [(0, 600, 2), (0, 500, 42), (1, 600, 2),
                                                                          (1, 500, 42)]
    assert total_eval_steps(recipe) == 2 * (2 * 600 + 42 * 500)
    assert [(b.window_steps, len(b.specs)) for b in eval_batches(make_recipe())] == [(600, 1)]  # no split: as before


def test_an_eval_loads_each_profile_once_and_its_step_count_loads_none(tmp_path, monkeypatch):
    import dct.loops.evaluate
    from dct.controllers.factory import make_controller

    loaded: list[str] = []
    resolve = dct.loops.evaluate.resolve_profile
    monkeypatch.setattr(dct.loops.evaluate, "resolve_profile", lambda ref, *a: loaded.append(ref) or resolve(ref, *a))
    recipe = make_recipe(
        eval={"profiles": ["i80_0400_veh2139", "stress-brake-20-0"], "seeds": [0, 1, 2]}, leader={"window_steps": 30}
    )
    assert total_eval_steps(recipe) == 3 * 2 * 30 and loaded == []
    dct.loops.evaluate.evaluate(recipe, tmp_path, make_controller(recipe), log=False)
    assert loaded == ["i80_0400_veh2139", "stress-brake-20-0"]
    with_test = make_recipe(eval={"profiles": ["i80_0400_veh1165"], "seeds": [0, 1]}, leader={"window_steps": 700})
    assert total_eval_steps(with_test) == sum(b.window_steps * len(b.specs) for b in eval_batches(with_test)) == 1000


def test_metrics_report_each_split_and_keep_the_headline_on_the_training_profiles():
    def trace(profile, error):
        tr = make_trace(spacing_error_m=np.array([[np.nan, error, error]] * 4))
        return tr.__class__(**{**tr.__dict__, "profile": profile})

    m = run_metrics([trace("i80_0400_veh2139", 1.0), trace("i80_0400_veh1165", 3.0), trace("i80_0400_veh1169", 3.0)])
    assert [ep["split"] for ep in m["per_episode"]] == ["train", "test", "test"]
    assert m["episodes"] == 1 and m["metrics"]["string_stability"]["mean"] == [1.0, 1.0]
    assert m["splits"]["test"]["episodes"] == 2 and m["splits"]["test"]["metrics"]["string_stability"]["mean"] == [9.0, 9.0]
    assert split_view(m, "test")["metrics"] == m["splits"]["test"]["metrics"] and split_view(m, "nope") is None
    assert extra_splits([("a", m)]) == ["test"] and extra_splits([("b", {"metrics": {}})]) == []


@pytest.mark.parametrize("ref", ["i80_0400_veh1165", "/tmp/copy/i80_0400_veh1254.csv"])
def test_training_refuses_test_split_leaders_before_any_run_exists(runs_dir, ref):
    recipe = make_recipe(algo={"name": "dct-marl"}, leader={"source": "mixed", "profiles": ["i80_0400_veh2139", ref]})
    with pytest.raises(RecipeError, match="test split"):
        train(recipe, runs_dir)
    assert not runs_dir.exists() or not list_runs(runs_dir)


def test_a_test_leader_named_in_eval_profiles_is_checked_against_the_window_it_is_driven():
    from dct.loops.validate import check_recipe

    test_leader = splits.split_profiles("test")[0]  # 50-59 s long: shorter than a 600-step window
    recipe = make_recipe(eval={"profiles": [test_leader]}, leader={"window_steps": 600})
    assert eval_batches(recipe)[0].window_steps == TEST_WINDOW_STEPS
    check_recipe(recipe)  # evaluation drives it for TEST_WINDOW_STEPS, which it holds
    with pytest.raises(RecipeError, match="eval.profiles"):  # 100 + 500 + 1 samples: more than it holds
        check_recipe(make_recipe(eval={"profiles": [test_leader], "offset_steps": 100}, leader={"window_steps": 600}))
