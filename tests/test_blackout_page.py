"""The blackout results page: generated from its rows (a hand edit of README.md fails here), the verdict
line computed from the ratios, rows files merged under one reference, policy seeds pooled into their
family's mean, and `dct stress --blackout-page` / `--blackout --policy` refusing bad input in one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dct.analysis.blackout import merge_rows, shown_rows, verdict, with_family_means
from dct.core.errors import InputError
from dct.report.blackout import page_folder, render_blackout_page, rows_json, s_i_ratio_text, verdict_line
from tests.test_cli import dct

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results" / "blackout"


def test_the_committed_page_is_its_rows_rendered_byte_for_byte():
    data = (PAGE / "rows.json").read_bytes()
    rows = merge_rows([("rows.json", json.loads(data))])
    folder = page_folder(PAGE, ROOT)  # the page names its folder relative to the checkout
    assert folder == "docs/results/blackout"
    assert render_blackout_page(rows, folder) == (PAGE / "README.md").read_text(encoding="utf-8")
    assert rows_json(rows) == data  # re-rendering rewrites rows.json unchanged


def _row(method, episodes_set="test", case="total", s_i=0.2, reference=False, **extra):
    ref_s_i = 0.2
    return {"episodes_set": episodes_set, "case": case, "method": method, "sensors": "radar + V2V",
            "reference": reference, "episodes": 42, "s_i": s_i, "worst_rms_jerk_mps3": 0.3, "min_gap_m": 4.0,
            "collisions": 0, "ratio": {"s_i": s_i / ref_s_i, "worst_rms_jerk_mps3": 1.0, "min_gap_m": 1.0}, **extra}


def _suite(ratios: dict[str, dict[tuple[str, str], float]]) -> list[dict]:
    tables = [("test", "total"), ("test", "loss50"), ("brake", "total")]
    rows = []
    for t in tables:
        rows.append(_row("acc-tuned", *t, reference=True))
        rows += [_row(m, *t, s_i=0.2 * by_table.get(t, 0.9)) for m, by_table in ratios.items()]
    return rows


def test_a_method_above_the_reference_in_one_case_does_not_degrade_gracefully():
    rows = _suite({"good": {}, "at-one": {("test", "loss50"): 1.0}, "slightly-over": {("brake", "total"): 1.01}})
    graceful, not_graceful = verdict(rows)
    assert graceful == ["good", "at-one"]  # exactly 1.0x is graceful: the bound is <=
    assert list(not_graceful) == ["slightly-over"]
    (table, q), = not_graceful["slightly-over"]
    assert table == ("brake", "total") and q == pytest.approx(1.01)
    line = verdict_line(rows)
    assert line.splitlines() == [line]  # one line
    yes, no = line.split("Do not:")
    assert "good" in yes and "at-one" in yes and "slightly-over" not in yes
    assert "slightly-over (1.01× in total (brake))" in no


def test_a_ratio_at_the_graceful_bound_prints_the_digits_that_decide_it():
    """The verdict compares the unrounded ratio with 1.0; the page never prints 1.00× for a ratio that is
    not exactly 1, so a method listed as not graceful never shows 1.00× (nor a graceful one above it)."""
    rows = _suite({"just-over": {("test", "loss50"): 1.004}, "just-under": {("test", "total"): 0.996},
                   "hair-over": {("brake", "total"): 1 + 1e-9}})
    graceful, not_graceful = verdict(rows)
    assert graceful == ["just-under"] and list(not_graceful) == ["just-over", "hair-over"]
    line = verdict_line(rows)
    assert "just-over (1.004× in loss50 (test))" in line and "hair-over (>1.000000× in total (brake))" in line
    assert "1.00×" not in line
    page = render_blackout_page(rows, "page")
    assert "(1.004×)" in page and "(0.996×)" in page and "(>1.000000×)" in page
    assert page.count("0.2000 (1.00×)") == 3  # S_i: only the reference's own rows, exactly 1
    assert [s_i_ratio_text(q) for q in (1.0, 1.2345, 0.9951, 1.0049, 0.99996, 1 - 1e-9, float("nan"))] == [
        "1.00", "1.23", "0.995", "1.005", "0.99996", "<1.000000", "nan"]


def test_a_method_missing_a_case_is_not_listed_as_graceful():
    rows = [r for r in _suite({"good": {}, "partial": {}}) if not (r["method"] == "partial" and r["case"] == "loss50")]
    graceful, not_graceful = verdict(rows)
    assert graceful == ["good"] and not_graceful["partial"] == [(("test", "loss50"), None)]
    assert "partial (not measured in loss50 (test))" in verdict_line(rows)


def _seed(s: int, s_i: float, **where):
    return _row(f"fam-s{s}", s_i=s_i, policy=f"fam-s{s}", family="fam", seed=s, seeds=1, **where)


def test_two_seeds_of_a_family_show_as_their_mean_with_a_seed_level_interval():
    ref = _row("acc-tuned", reference=True)
    rows = with_family_means([ref, _seed(0, 0.10), _seed(1, 0.14)])
    family = rows[-1]
    assert family["seeds"] == 2 and family["family"] == "fam"
    assert family["s_i"] == pytest.approx(0.12) and family["ratio"]["s_i"] == pytest.approx(0.6)
    assert 0.10 <= family["s_i_lo"] < family["s_i"] < family["s_i_hi"] <= 0.14
    assert [r["method"] for r in shown_rows(rows)] == ["acc-tuned", family["method"]]
    one = with_family_means([ref, _seed(0, 0.10)])
    assert [r["method"] for r in shown_rows(one)] == ["acc-tuned", "fam-s0"]  # one seed: its own row, no mean
    # a rows file's family rows are recomputed, never read: a stale mean is replaced
    assert with_family_means([*rows[:-1], {**family, "s_i": 9.0}]) == rows


def test_rows_files_merge_under_one_reference_and_refuse_what_does_not_fit():
    legacy = [_row("acc-tuned", reference=True), _row("path")]
    other = [_row("reference paper-acc-tuned", reference=True), _seed(0, 0.1)]
    merged = merge_rows([("a.json", legacy), ("b.json", other)])
    assert [(r["method"], r["reference"]) for r in merged] == [("acc-tuned", True), ("path", False), ("fam-s0", False)]
    moved = [_row("reference x", reference=True, s_i=0.3), _row("q")]
    with pytest.raises(InputError, match="c.json: its reference on test/total"):
        merge_rows([("a.json", legacy), ("c.json", moved)])
    with pytest.raises(InputError, match="path on test/total is already in a.json"):
        merge_rows([("a.json", legacy), ("d.json", [_row("acc-tuned", reference=True), _row("path")])])
    with pytest.raises(InputError, match="e.json: not blackout rows"):
        merge_rows([("e.json", {"rows": []})])
    unflagged = [{k: v for k, v in r.items() if k != "reference"} for r in legacy]
    for rows in (unflagged, [legacy[0], unflagged[1]]):  # which row is the reference is never guessed
        with pytest.raises(InputError, match="f.json: its rows do not say which is the reference"):
            merge_rows([("f.json", rows)])


def test_blackout_page_writes_nothing_on_bad_input_and_refuses_a_bad_policy_in_one_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    out = tmp_path / "page"
    for args in (("--blackout-page", str(bad), "--out", str(out)), ("--blackout-page", str(tmp_path / "none.json"),
                 "--out", str(out)), ("--blackout-page", str(PAGE / "rows.json"))):
        lines = dct("stress", *args, code=2).output.strip().splitlines()
        assert len(lines) == 1, lines
    assert not out.exists()
    lines = dct("stress", "--blackout", "--policy", "no-such-policy", code=2).output.strip().splitlines()
    assert len(lines) == 1 and "no-such-policy" in lines[0]
    lines = dct("stress", "--policy", "blackout-dct-s0", code=2).output.strip().splitlines()
    assert len(lines) == 1 and "--blackout" in lines[0]


def test_blackout_page_renders_rows_files_into_the_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rows = _suite({"good": {}, "over": {("test", "total"): 1.2}})
    (tmp_path / "a.json").write_text(json.dumps(rows))
    dct("stress", "--blackout-page", "a.json", "--out", "page")
    text = (tmp_path / "page" / "README.md").read_text(encoding="utf-8")
    assert text.splitlines()[2] == verdict_line(rows)
    assert "dct stress --blackout-page page/rows.json --out page" in text
    assert json.loads((tmp_path / "page" / "rows.json").read_text()) == merge_rows([("a.json", rows)])


def test_policy_resolves_a_shipped_policy_to_its_seed_rows_fields():
    from dct.cli.stress_cmd import _policy_methods

    (label, recipe, _, fields), = _policy_methods("blackout-dct-s0", None, None)
    assert label == "blackout-dct-s0" and recipe.senses == "radar + V2V"
    assert fields["policy"] == "blackout-dct-s0" and fields["family"] == "blackout-dct" and fields["seed"] == 0
    assert fields["seeds"] == 1


def test_policy_method_runs_every_seed_of_its_family_and_adds_their_mean(tmp_path, monkeypatch):
    """The CLI's glue with the suite itself stubbed: each seed's rows carry its policy, and the family's
    mean follows them."""
    import dct.loops.blackout as suite
    from dct.policies.catalog import recommended, recommended_policies

    method = next(iter(recommended()))
    seeds = recommended_policies()[method]
    assert len(seeds) >= 2

    def fake_rows(methods, **_):
        return [_row(name, s_i=0.1 + 0.01 * i, reference=i == 0) for i, (name, _, _) in enumerate(methods)]

    monkeypatch.setattr(suite, "blackout_rows", fake_rows)
    out = tmp_path / "rows.json"
    dct("stress", "--blackout", "--policy", method, "--out", str(out), "-q")
    rows = json.loads(out.read_text())
    assert [r.get("policy") for r in rows] == [None, *(p.name for p in seeds), None]
    family = rows[-1]
    assert family["seeds"] == len(seeds) and family["s_i_lo"] <= family["s_i"] <= family["s_i_hi"]
    assert all(r["command"] == f"dct stress --blackout --policy {method}" for r in rows[1:-1])
