"""`dct eval --checkpoint all|FIRST:LAST`, `dct checkpoints` and time to quality from a run's checkpoint evals."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from dct.analysis.checkpoint_curve import SET_TAG, collision_free_from, first_at_quality
from dct.core.errors import CheckpointError
from dct.loops.checkpoint_evals import EVAL_SET, CheckpointSelection, eval_sets, parse_checkpoints
from dct.loops.evaluate import total_eval_steps
from dct.loops.stress import stress_recipe, stress_steps
from dct.record.checkpoint import checkpoint_times, load_checkpoint
from dct.record.writer import McapRecorder
from dct.registry import create_run, find_run, list_runs
from tests.helpers import make_recipe
from tests.test_cli import dct

TINY = [
    "--set", "train.warmup_steps=64", "--set", "train.batch_size=32", "--set", "sim.envs=2",
    "--set", "leader.window_steps=50", "--set", "record.checkpoint_every_steps=100",
    "--set", "eval.profiles=[i80_0400_veh2139]", "--set", "leader.synthetic.count=2",
    "--set", "algo.hidden=16",  # small nets: a quarter less CPU a run; no test here reads their width
]  # fmt: skip
ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- which checkpoints
@pytest.mark.parametrize(
    ("text", "first", "last", "single"),
    [
        ("all", None, None, False), ("ALL", None, None, False), ("100000:", 100_000, None, False),
        (":50k", None, 50_000, False), ("20000:60000", 20_000, 60_000, False), ("100k", 100_000, 100_000, True),
        ("1_000", 1_000, 1_000, True), ("2M", 2_000_000, 2_000_000, True), (" 5 : 5 ", 5, 5, False), (":", None, None, False),
    ],
)  # fmt: skip
def test_checkpoint_selections_parse(text, first, last, single):
    assert parse_checkpoints(text) == CheckpointSelection(first, last, single)


@pytest.mark.parametrize("text", ["", "abc", "5:3", "1:2:3", "-5", "10x", "1.5k", "1__0", "k", "100000:all"])
def test_bad_checkpoint_selections_are_refused(text):
    with pytest.raises(CheckpointError) as err:
        parse_checkpoints(text)
    assert err.value.exit_code == 2 and "--checkpoint" in str(err.value)


def test_a_selection_picks_the_checkpoints_in_its_range():
    have = [20_000, 40_000, 60_000, 100_000]
    assert parse_checkpoints("all").pick(have) == have
    assert parse_checkpoints("40k:").pick(have) == [40_000, 60_000, 100_000]
    assert parse_checkpoints(":40000").pick(have) == [20_000, 40_000]
    assert parse_checkpoints("41k:99k").pick(have) == [60_000]
    assert parse_checkpoints("200k:").pick(have) == []


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["--run", "nope", "--checkpoint", "5:3"], "ends (3) before it starts (5)"),
        (["--run", "nope", "--checkpoint", "abc"], "'abc' is not a step count"),
        (["recipes/demo/path-cacc.yaml", "--checkpoint", "all"], "needs --run ID"),
        (["--run", "nope", "--checkpoint", "all", "--sumo-fcd", "x.xml"], "no --sumo-fcd"),
    ],
)
def test_eval_refuses_a_bad_checkpoint_selection_in_one_red_line(runs_dir, args, said):
    out = dct("eval", *args, code=2).output
    assert out.startswith("error: ") and said in out and len(out.strip().splitlines()) == 1


def test_the_stress_suite_is_its_leaders_not_also_the_recipes_test_split():
    recipe = make_recipe(eval={"profiles": ["i80_0400_veh2139"], "splits": ["test"]}, leader={"window_steps": 50})
    r = stress_recipe(recipe, "nominal", True)
    assert r.eval.splits == []
    assert total_eval_steps(r) == stress_steps(recipe, ["nominal"], [True], None, [0])


@pytest.mark.parametrize("splits", [[], ["train"], ["test"], ["train", "test"]])
def test_a_checkpoint_set_always_adds_the_test_split_and_its_help_says_so(splits):
    import inspect

    from dct.cli.eval_cmd import eval_command

    recipe = make_recipe(eval={"profiles": ["i80_0400_veh2139"], "splits": splits}, leader={"window_steps": 50})
    sets = eval_sets(recipe, stress=False)
    assert list(sets) == [EVAL_SET]
    evaluated = sets[EVAL_SET].eval
    assert evaluated.splits.count("test") == 1 and [s for s in evaluated.splits if s != "test"] == [
        s for s in splits if s != "test"
    ]
    assert evaluated.profiles == ["i80_0400_veh2139"]  # the recipe's own leaders stay
    help_text = inspect.signature(eval_command).parameters["checkpoint"].default.help
    assert "test split always added" in help_text, help_text


# --------------------------------------------------------------------------- time to quality
def _row(step, s_i, collisions=0, probe="train", wall_s=None):
    sets = {} if s_i is None else {probe: {"mean_s_i": s_i, "collisions": collisions}, "stress": {"collisions": 0}}
    return {"env_steps": step, "wall_s": wall_s, "wall_from": "meta", "sets": sets, "eval_runs": {}}


def test_time_to_quality_is_the_first_checkpoint_at_the_bar_without_a_collision():
    rows = [_row(50, 0.5), _row(100, 0.09, collisions=1), _row(150, None), _row(200, 0.12), _row(250, 0.11),
            _row(300, 0.05)]  # fmt: skip
    assert first_at_quality(rows, 0.11)["env_steps"] == 250  # 100 collided, 150 was not evaluated
    assert first_at_quality(rows, 0.08)["env_steps"] == 300
    assert first_at_quality(rows, 0.01) is None
    assert first_at_quality(rows, 0.11, probe="test") is None  # no row has that set


def test_collision_free_from_is_the_start_of_the_last_collision_free_stretch():
    rows = [_row(50, 0.5, 1), _row(100, 0.2), _row(150, 0.2, 2), _row(200, 0.1), _row(250, None), _row(300, 0.1)]
    assert collision_free_from(rows) == 200  # 250 not evaluated: it neither breaks nor starts the stretch
    assert collision_free_from([*rows, _row(350, 0.1, 1)]) is None
    assert collision_free_from([_row(50, None)]) is None


# --------------------------------------------------------------------------- wall time of a checkpoint
def _torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def test_a_checkpoint_without_recorded_wall_time_is_timed_by_when_it_was_written(tmp_path):
    run = create_run(tmp_path, "dct", 0, "train", "x\n", "x\n")
    rec = McapRecorder(run.log_path, {"id": run.id})
    rec.attach("checkpoint-100.pt", _torch_bytes({"learner": {}, "meta": {"env_steps": 100, "log_ns": 1}}), 0)
    rec.attach("checkpoint-200.pt", _torch_bytes({"learner": {}, "meta": {"env_steps": 200, "log_ns": 2,
                                                                         "wall_s": 12.5}}), 0)  # fmt: skip
    rec.close()
    run.finish("done")
    written_by_s = time.time()
    first, second = checkpoint_times(find_run(tmp_path, run.id))
    assert (first.env_steps, first.wall_from) == (100, "clock")
    created_s = _iso_s(run.info["created"])
    assert 0 < first.wall_s <= written_by_s - created_s + 1e-3
    assert (second.env_steps, second.wall_s, second.wall_from) == (200, 12.5, "meta")


def _iso_s(text: str) -> float:
    import datetime as dt

    return dt.datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


# --------------------------------------------------------------------------- end to end on a tiny trained run
@pytest.fixture
def trained(runs_dir, one_torch_thread):
    """A tiny DCT-MARL run (numpy backend): checkpoints at 100 and 200 steps, then resumed to 300."""
    dct("train", "recipes/quickstart.yaml", *TINY, "--max-steps", "200", "-q")
    run_id = list_runs(runs_dir, kind="train")[0]["id"]
    dct("train", "--resume", run_id, "--max-steps", "300", "-q")
    return runs_dir, find_run(runs_dir, run_id)


def _evals_of(runs_dir, run_id):
    return [r for r in list_runs(runs_dir, kind="eval") if r["parent"] == run_id]


@pytest.mark.slow
def test_a_plain_eval_of_one_checkpoint_on_the_runs_own_recipe_joins_the_curve(trained):
    runs_dir, run = trained
    dct("eval", "--run", run.id, "--checkpoint", "200", "-q")  # the run's own eval set, one checkpoint
    dct("eval", "--run", run.id, "--checkpoint", "100", "--set", "eval.seeds=[3]", "-q")  # another eval set
    by_step = {e["checkpoint"]: e["id"] for e in _evals_of(runs_dir, run.id)}
    rows = {r["env_steps"]: r for r in json.loads(dct("checkpoints", run.id, "--json").output)["rows"]}
    assert rows[200]["eval_runs"] == {"eval": by_step[200]} and set(rows[200]["sets"]) == {"train", "test"}
    assert rows[100]["eval_runs"] == {} and rows[100]["sets"] == {}  # not the recipe's eval set: not its curve
    assert "1 evaluated" in dct("checkpoints", run.id).output


@pytest.mark.slow
def test_every_checkpoint_is_evaluated_and_the_curve_reads_their_metrics(trained, tmp_path):
    runs_dir, run = trained
    times = checkpoint_times(run)
    assert [t.env_steps for t in times] == [100, 200, 300] and {t.wall_from for t in times} == {"meta"}
    walls = [t.wall_s for t in times]
    assert walls == sorted(walls) and walls[0] > 0  # the resumed segment's clock continues the first one's
    assert load_checkpoint(run, 300)[1]["meta"]["wall_s"] == walls[2]

    dct("eval", "--run", run.id, "--checkpoint", "all", "--set", "leader.window_steps=50", "-q")
    evals = _evals_of(runs_dir, run.id)
    assert sorted((e["checkpoint"], e["tags"][SET_TAG]) for e in evals) == [
        (s, tag) for s in (100, 200, 300) for tag in ("eval", "stress")]  # fmt: skip
    for e in evals:
        metrics = json.loads((runs_dir / e["id"] / "metrics.json").read_text())
        assert metrics["checkpoint"] == e["checkpoint"] and e["status"] == "done"
        if e["tags"][SET_TAG] == "eval":  # the recipe's profile, and the test split added
            assert metrics["episodes"] == 1 and metrics["splits"]["test"]["episodes"] == 42
        else:
            assert {ep["profile"] for ep in metrics["per_episode"]} == {
                "stress-brake-20-0", "stress-brake-20-2", "stress-brake-30-0", "stress-stop-go", "stress-highway-waves"}

    # a range, without the stress leaders: only 200 and 300 again; the newer evals are the ones the curve reads
    dct("eval", "--run", run.id, "--checkpoint", "200:", "--no-stress", "--set", "leader.window_steps=50", "-q")
    evals = _evals_of(runs_dir, run.id)
    assert sorted(e["checkpoint"] for e in evals if e["tags"][SET_TAG] == "eval") == [100, 200, 200, 300, 300]
    newest = {}
    for e in sorted(evals, key=lambda e: e["created"]):
        newest[(e["checkpoint"], e["tags"][SET_TAG])] = e["id"]

    rows = json.loads(dct("checkpoints", run.id, "--json").output)["rows"]
    assert [r["env_steps"] for r in rows] == [100, 200, 300]
    for r in rows:
        assert r["wall_s"] == pytest.approx(walls[[100, 200, 300].index(r["env_steps"])])
        assert r["eval_runs"] == {"eval": newest[(r["env_steps"], "eval")], "stress": newest[(r["env_steps"], "stress")]}
        ev = json.loads((runs_dir / r["eval_runs"]["eval"] / "metrics.json").read_text())
        st = json.loads((runs_dir / r["eval_runs"]["stress"] / "metrics.json").read_text())
        expect = {"train": (ev["metrics"], [p for p in ev["per_episode"] if p["split"] != "test"]),
                  "test": (ev["splits"]["test"]["metrics"], [p for p in ev["per_episode"] if p["split"] == "test"]),
                  "stress": (st["metrics"], st["per_episode"])}
        assert set(r["sets"]) == set(expect)
        for name, (agg, episodes) in expect.items():
            got, s_i = r["sets"][name], agg["string_stability"]["mean"]
            assert got["string_stability"] == s_i
            assert got["mean_s_i"] == pytest.approx(sum(s_i) / len(s_i))
            assert got["mean_s_i_from_cav2"] == pytest.approx(sum(s_i[1:]) / len(s_i[1:]))
            assert got["max_rms_jerk_mps3"] == pytest.approx(max(agg["rms_jerk_mps3"]["mean"]))
            assert got["collisions"] == sum(sum(p["metrics"]["collisions"]) for p in episodes)
            assert got["episodes"] == len(episodes)
            gaps = [g for p in episodes for g in p["metrics"]["min_gap_m"] if g is not None]
            assert got["min_gap_m"] == pytest.approx(min(gaps))

    png = tmp_path / "curve.png"
    out = dct("checkpoints", run.id[:24], "--png", str(png)).output
    assert png.read_bytes()[:4] == b"\x89PNG" and "3 checkpoint(s), 3 evaluated" in out
    first_train = f"{rows[0]['sets']['train']['mean_s_i_from_cav2']:.3f}"
    assert any(line.split()[:1] == ["100"] and first_train in line for line in out.splitlines())
    said = dct("checkpoints", newest[(100, "eval")], code=2).output
    assert said.startswith("error: ") and f"its training run: {run.id}" in said

    # time to quality read off these evals: with a bar nothing misses, the first collision-free checkpoint
    out_dir = tmp_path / "ttq"
    res = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_train.py"), "--to-quality", "--from-run", run.id,
         "--runs-dir", str(runs_dir), "--bar", "1e12", "--write", "--out", str(out_dir), "--name", "t"],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    result = json.loads((out_dir / "t.json").read_text())
    assert [c["env_steps"] for c in result["curve"]] == [100, 200, 300]
    picked = first_at_quality(rows, 1e12)
    assert (result["reached"] or {}).get("env_steps") == (picked or {}).get("env_steps")
    if picked:
        assert result["reached"]["train_wall_s"] == pytest.approx(picked["wall_s"]) and "as recorded" in res.stdout
    assert (out_dir / "t.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_time_to_quality_while_training_on_sumo_probes_the_learner_as_it_trains(tmp_path):
    """The live harness on a SUMO recipe: its probes must not open a second libsumo (that closed the
    training's simulation at the first probe), and each probe must see the weights trained so far (a probe's
    own learner copy used to replace the trained one, so every later probe re-read the first copy)."""
    # three probes, each after updates began: enough to tell a live learner from a stale copy
    sets = ["sim.backend=sumo", "sim.envs=2", "train.total_steps=600", "train.warmup_steps=100",
            "train.batch_size=32", "leader.window_steps=50"]  # fmt: skip
    res = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_train.py"), "--to-quality", "--recipe",
         str(ROOT / "recipes" / "quickstart-dct.yaml"), *[a for kv in sets for a in ("--set", kv)],
         "--eval-every", "200", "--eval-profiles", "1", "--bar", "0", "--out", str(tmp_path), "--name", "live"],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    curve = json.loads((tmp_path / "live.json").read_text())["curve"]
    assert [c["env_steps"] // 200 for c in curve] == [1, 2, 3]
    probed = [c["mean_S_i"] for c in curve if c["mean_S_i"] is not None]
    assert len(probed) >= 2 and len(set(probed)) == len(probed), curve
