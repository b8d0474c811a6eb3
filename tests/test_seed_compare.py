"""`dct compare`'s seed-level tables: grouping runs into methods, seeds × episodes, bold only where CIs separate."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rich.console import Console

from dct.analysis import compare


def fake_metrics(s_by_profile: dict[str, list[list[float]]]) -> dict:
    """run_metrics-shaped dict: per profile a list of episodes, each a per-CAV S_i list."""
    per_episode = [
        {"profile": prof, "metrics": {"string_stability": ep, "comfort": [1.0 - v for v in ep]}}
        for prof, eps in s_by_profile.items()
        for ep in eps
    ]
    return {"cavs": ["CAV1", "CAV2"], "per_episode": per_episode}


def method(seed_levels: list[float], spread: float = 0.01, profiles=("a", "b", "c")) -> list:
    """One run per seed; each seed's level shifts every episode of it."""
    rng = np.random.default_rng(int(sum(seed_levels) * 1000))
    runs = []
    for seed, level in enumerate(seed_levels):
        eps = {p: [[level + spread * rng.standard_normal(), 2 * level] for _ in range(3)] for p in profiles}
        runs.append((seed, fake_metrics(eps)))
    return runs


def test_mean_is_over_seeds_of_per_seed_means():
    runs = method([0.1, 0.2, 0.6])
    data = compare.seed_compare_data([("m", runs)], ("string_stability",), reps=200)
    est = data["metrics"]["string_stability"]["rows"][0]["mean"][0]
    per_seed = [np.mean([ep["metrics"]["string_stability"][0] for ep in rm["per_episode"]]) for _, rm in runs]
    assert est["value"] == pytest.approx(np.mean(per_seed))
    assert est["lo"] < est["value"] < est["hi"]
    assert data["methods"][0] == {"label": "m", "n_seeds": 3, "episodes_per_seed": [9, 9, 9], "unit": "seeds"}


def test_best_is_marked_only_where_intervals_separate():
    clear = [("good", method([0.10, 0.11, 0.12])), ("bad", method([0.50, 0.52, 0.51]))]
    best = compare.seed_compare_data(clear, ("string_stability", "comfort"), reps=300)["metrics"]
    assert best["string_stability"]["best"] == [[0], [0]]  # lower S_i
    assert best["comfort"]["best"] == [[0], [0]]  # higher G_i (here 1 - S_i) is better
    # seeds that straddle each other: the point estimates differ but the intervals overlap
    mixed = [("a", method([0.1, 0.5, 0.3])), ("b", method([0.2, 0.6, 0.35]))]
    data = compare.seed_compare_data(mixed, ("string_stability",), reps=300)["metrics"]["string_stability"]
    rows = data["rows"]
    assert rows[0]["mean"][0]["value"] < rows[1]["mean"][0]["value"]
    assert data["best"] == [[], []]


def test_a_single_seed_resamples_episodes_and_says_so():
    runs = [(0, fake_metrics({"a": [[0.1, 0.2], [0.3, 0.4]], "b": [[0.2, 0.3]]}))]
    data = compare.seed_compare_data([("one", runs)], ("string_stability",), reps=200)
    assert data["methods"][0]["unit"] == "episodes" and data["methods"][0]["n_seeds"] == 1
    est = data["metrics"]["string_stability"]["rows"][0]["mean"][0]
    assert est["value"] == pytest.approx(0.2) and est["lo"] < est["hi"]
    assert compare.size_label(data["methods"][0]) == "1 × 3 ep."


def test_runs_sharing_a_seed_are_one_seed():
    a = method([0.1])[0][1]
    data = compare.seed_compare_data([("m", [(0, a), (0, a), (1, a)])], ("string_stability",), reps=50)
    assert data["methods"][0]["n_seeds"] == 2 and data["methods"][0]["episodes_per_seed"] == [18, 9]


def test_table_says_seeds_by_episodes_and_bolds_separated_cells():
    data = compare.seed_compare_data(
        [("good", method([0.10, 0.11, 0.12])), ("bad", method([0.50, 0.52, 0.51]))],
        ("string_stability",),
        reps=300,
    )
    table = compare.seed_compare_table(data)
    assert [c.header for c in table.columns][:3] == ["Metric", "Method", "seeds × ep."]
    assert [str(c) for c in table.columns[2].cells] == ["3 × 9", "3 × 9"]
    cav1 = list(table.columns[3].cells)
    assert [c.style for c in cav1] == ["bold", ""]
    assert str(cav1[0]).startswith("0.11") and "[" in str(cav1[0])
    console = Console(record=True, width=200)
    console.print(table)
    assert "stratified bootstrap" in console.export_text()


def test_probability_of_improvement_direction():
    methods = [("good", method([0.10, 0.11, 0.12])), ("bad", method([0.50, 0.52, 0.51]))]
    data = compare.improvement_data(methods, "string_stability", reps=200)
    assert data["matrix"][0][1]["value"] == 1.0 and data["matrix"][1][0]["value"] == 0.0
    assert data["units"][0][1] == "seeds" and data["matrix"][0][0] is None
    one = [("good", method([0.1])), ("bad", method([0.5, 0.6]))]
    assert compare.improvement_data(one, reps=50)["units"][0][1] == "episodes"


def test_group_methods_by_recipe_without_seed():
    base = {"name": "p", "seed": 0, "algo": {"name": "path-cacc", "c1": 0.5}}
    entries = [
        ("p", base, "r0"),
        ("p", {**base, "seed": 1}, "r1"),
        ("p", {**base, "algo": {"name": "path-cacc", "c1": 0.0}}, "r2"),
        ("q", {**base, "name": "q"}, "r3"),
        ("p", None, "r4"),
    ]
    groups = compare.group_methods(entries)
    assert [payloads for _, payloads in groups] == [["r0", "r1"], ["r2"], ["r3"], ["r4"]]
    assert groups[0][0] == "p (algo.c1=0.5)" and groups[1][0] == "p (algo.c1=0.0)" and groups[2][0] == "q"


@pytest.mark.slow
def test_cli_compare_groups_seeds(runs_dir, monkeypatch):
    from tests.test_cli import SMALL, dct

    monkeypatch.setenv("COLUMNS", "250")  # one table row per line

    for seed in (0, 1):
        dct("eval", "recipes/demo/path-cacc.yaml", *SMALL, "--set", f"seed={seed}", "-q")
    dct("eval", "recipes/demo/dwoc.yaml", *SMALL, "-q")
    ids = [r["id"] for r in json.loads(dct("runs", "--json").output)]
    out = dct("compare", *ids, "--metric", "string_stability").output
    assert "2 × 1" in out and "1 × 1 ep." in out and "P(row improves on column)" in out
    assert "seeds × ep." in out
    bad = dct("compare", *ids, "--stat", "median", code=2).output
    assert "'median' is not one of 'mean', 'iqm'" in bad and bad.count("\n") == 1


def test_improvement_builds_each_methods_matrices_once_not_once_per_pair(monkeypatch):
    """Review: the score matrices were rebuilt for every ordered pair of methods (O(M²))."""
    methods = [(f"m{k}", method([0.1 * (k + 1), 0.1 * (k + 1) + 0.05])) for k in range(4)]
    methods.append(("single", method([0.3])))  # one seed: every pair with it is over episodes
    calls = []
    real = compare.method_scores
    monkeypatch.setattr(compare, "method_scores", lambda *a, **kw: calls.append(1) or real(*a, **kw))
    data = compare.improvement_data(methods, "string_stability", reps=50)
    n_cavs = 2
    # by seed for the four multi-seed methods, by episode for all five (pairs with `single`): once each
    assert len(calls) == (4 + 5) * n_cavs
    assert data["units"][0][4] == "episodes" and data["units"][0][1] == "seeds"
    assert data["matrix"][0][1]["value"] > 0.5  # m0 (lower S_i) improves on m1


def test_view_methods_narrows_every_method_and_drops_the_empty():
    a = fake_metrics({"a": [[0.1, 0.2]]})
    b = fake_metrics({"b": [[0.3, 0.4]]})
    grouped = [("A", [(0, a), (1, b)]), ("B", [(0, b)])]
    only_a = compare.view_methods(grouped, lambda rm: rm if rm["per_episode"][0]["profile"] == "a" else None)
    assert only_a == [("A", [(0, a)])]
