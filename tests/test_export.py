"""dct export: the long step table and per-episode table (parquet and csv) match the log; TensorBoard scalars read back."""

import csv
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from dct.cli.main import app
from dct.export import episode_columns, step_columns, tensorboard_scalars, write_table
from tests.helpers import make_arrays

RUNNER = CliRunner()
SMALL = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.seeds=[0, 1]", "--set", "leader.window_steps=40"]


@pytest.fixture(scope="module")
def eval_run(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    res = RUNNER.invoke(app, ["eval", "recipes/demo/dwoc.yaml", *SMALL, "-q", "--runs-dir", str(runs)])
    assert res.exit_code == 0, res.output
    (run_dir,) = runs.iterdir()
    return runs, run_dir


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return rows


def test_step_table_rows_are_receiver_vehicles_with_per_sender_comm_columns():
    from dct.analysis.episodes import episodes_from_messages
    from dct.record.messages import step_messages

    arrays = [make_arrays(n_envs=1, n_vehicles=4, seed=s, step=s + 1) for s in range(3)]
    msgs: dict = {}
    for k, a in enumerate(arrays):
        for topic, m in step_messages(a, 0).items():
            msgs.setdefault(topic, []).append((k, m))
    (trace,) = episodes_from_messages(msgs)
    cols = step_columns(trace)
    assert len(cols["cav"]) == 3 * 4
    row = 2 * 4 + 3  # third step, receiver CAV3
    assert cols["step"][row] == 3 and cols["cav"][row] == 3
    assert cols["speed_mps"][row] == pytest.approx(arrays[2].speed_mps[0, 3], abs=1e-6)
    for s in range(4):
        expect = arrays[2].delay_ms[0, s, 3]  # [sender][receiver]
        got = cols[f"delay_ms_from_{s}"][row]
        assert (math.isnan(got) and math.isnan(expect)) or got == pytest.approx(expect, abs=1e-3)
        assert cols[f"dropped_from_{s}"][row] == arrays[2].dropped[0, s, 3]
        assert cols[f"used_from_{s}"][row] == bool(arrays[2].adjacency[0, s, 3])
    assert np.isnan(cols["gap_m"][0]) and cols["is_leader"][0]  # the leader has no predecessor


def test_export_parquet_and_csv_match_the_log_and_metrics(eval_run, tmp_path):
    import orjson
    import pyarrow.parquet as pq

    from dct.analysis.episodes import episodes_from_run

    runs, run_dir = eval_run
    res = RUNNER.invoke(app, ["export", run_dir.name, "--runs-dir", str(runs), "-q"])
    assert res.exit_code == 0, res.output
    traces = episodes_from_run(run_dir)
    steps = pq.read_table(run_dir / "export" / "steps.parquet").to_pydict()
    n = traces[0].n_vehicles
    assert len(steps["t_s"]) == sum(tr.n_steps for tr in traces) * n
    second = traces[1]
    k = (traces[0].n_steps + 5) * n + 2  # second episode, 6th step, CAV2
    assert (steps["episode"][k], steps["cav"][k]) == (second.episode, 2)
    assert steps["position_m"][k] == pytest.approx(second.position_m[5, 2])
    assert steps["used_from_1"][k] == bool(second.adjacency[5, 1, 2])
    episodes = pq.read_table(run_dir / "export" / "episodes.parquet").to_pydict()
    metrics = orjson.loads((run_dir / "metrics.json").read_bytes())
    assert len(episodes["cav"]) == 2 * (n - 1)
    want = metrics["per_episode"][1]["metrics"]["rms_spacing_error_m"][2]
    assert episodes["rms_spacing_error_m"][(n - 1) + 2] == pytest.approx(want)

    out = tmp_path / "csv"
    res = RUNNER.invoke(app, ["export", run_dir.name, "--runs-dir", str(runs), "--format", "csv", "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    rows = _read_csv(out / "steps.csv")
    assert len(rows) == len(steps["t_s"])
    assert float(rows[k]["position_m"]) == pytest.approx(steps["position_m"][k])
    assert rows[0]["gap_m"] == "" and rows[0]["is_leader"] == "True"  # NaN -> empty cell (pandas: NaN)
    assert len(_read_csv(out / "episodes.csv")) == len(episodes["cav"])


def test_write_table_rejects_unknown_format_and_mismatched_batches(tmp_path):
    from dct.core.errors import DctError

    with pytest.raises(DctError, match="unknown format"):
        write_table([{"a": np.zeros(1)}], tmp_path / "x.xls", "xls")
    with pytest.raises(DctError, match="different columns"):
        write_table([{"a": np.zeros(1)}, {"b": np.zeros(1)}], tmp_path / "x.csv", "csv")


def test_episode_columns_nan_where_undefined():
    cols = episode_columns([{"env": 0, "episode": 2, "profile": "p", "seed": 1, "length_steps": 9,
                             "collided": False, "metrics": {"min_ttc_s": [None, 3.0]}}])
    assert cols["cav"].tolist() == [1, 2]
    assert math.isnan(cols["min_ttc_s"][0]) and cols["min_ttc_s"][1] == 3.0
    assert np.isnan(cols["comfort"]).all()


def _train_log(run_dir):
    from dct.record.writer import McapRecorder

    run_dir.mkdir(parents=True)
    with McapRecorder(run_dir / "log.mcap", {}) as rec:
        for k in range(3):
            rec.write("/train/update", {"env_steps": 100 * (k + 1), "update": k, "alpha": 0.5 / (k + 1),
                                        "losses": {"actor": -1.0 * k, "critic": 2.0 + k}, "grad_norms": {"actor": 1.5},
                                        **({"env_steps_per_s": 40.0 * k} if k else {})},  # the first: no rate
                      (k + 1) * 10**9)
            rec.write("/train/episode", {"env": 0, "episode": k, "step": 50, "profile": "p", "seed": 0,
                                         "length_steps": 50, "terminated": False, "returns": [-1.0 - k, -3.0 - k],
                                         "collisions": 0, "metrics": {"comfort": [0.5, None]},
                                         "env_steps": 100 * (k + 1) + 50}, (k + 1) * 10**9 + 1)


def test_tensorboard_scalars_read_back_with_event_accumulator(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from dct.export import write_tensorboard

    run_dir = tmp_path / "run"
    _train_log(run_dir)
    for _ in range(2):  # a re-export replaces the curves
        folder, n = write_tensorboard(run_dir, tmp_path / "tb", "run")
    acc = EventAccumulator(str(folder))
    acc.Reload()
    assert "losses/critic" in acc.Tags()["scalars"] and "train/alpha" in acc.Tags()["scalars"]
    critic = acc.Scalars("losses/critic")
    assert [(e.step, e.value) for e in critic] == [(100, 2.0), (200, 3.0), (300, 4.0)]
    ret = acc.Scalars("episode/return_mean")
    assert [(e.step, e.value) for e in ret] == [(150, -2.0), (250, -3.0), (350, -4.0)]
    assert [e.value for e in acc.Scalars("metrics/comfort")] == [0.5, 0.5, 0.5]  # mean over defined CAVs
    assert [(e.step, e.value) for e in acc.Scalars("train/env_steps_per_s")] == [(200, 40.0), (300, 80.0)]
    assert len(list(folder.glob("events.out.tfevents.*"))) == 1
    assert n == sum(len(acc.Scalars(t)) for t in acc.Tags()["scalars"])


def test_tensorboard_refuses_a_run_without_training_and_scalars_skip_missing():
    assert tensorboard_scalars({"/train/update": [(0, {"env_steps": 5, "losses": {}})]}) == []
    res = RUNNER.invoke(app, ["export", "nope", "--tensorboard", "x"])
    assert res.exit_code == 2


def test_export_tensorboard_cli_on_an_eval_run_is_one_line(eval_run, tmp_path):
    runs, run_dir = eval_run
    res = RUNNER.invoke(app, ["export", run_dir.name, "--runs-dir", str(runs), "--tensorboard", str(tmp_path)])
    assert res.exit_code == 2 and "not a training run" in res.output and res.output.count("\n") == 1


def test_exported_tables_of_several_runs_group_by_method_and_split(tmp_path):
    """Two methods, episodes of the train and test splits: the tables concatenate across runs and
    pandas groups them by method and split; identity columns lead; one name (`cav`) per vehicle."""
    pd = pytest.importorskip("pandas")
    from tests.helpers import run_cli

    runs = tmp_path / "runs"
    profiles = "eval.profiles=[i80_0400_veh2139, i80_0400_veh1165]"  # one train leader, one test leader
    for recipe in ("recipes/demo/path-cacc.yaml", "recipes/paper/acc.yaml"):
        run_cli("eval", recipe, "--set", profiles, "--set", "eval.seeds=[0]", "--set", "eval.splits=[]",
                "--set", "leader.window_steps=40", "--set", "record.scene=false", "-q", "--runs-dir", runs)
    steps, episodes = [], []
    for run_dir in sorted(p for p in runs.iterdir() if p.is_dir()):
        res = run_cli("export", run_dir.name, "--format", "csv", "-q", "--runs-dir", runs)
        assert res.exit_code == 0, res.output
        steps.append(pd.read_csv(run_dir / "export" / "steps.csv"))
        episodes.append(pd.read_csv(run_dir / "export" / "episodes.csv"))
    steps, episodes = pd.concat(steps), pd.concat(episodes)
    lead = ["run_id", "method", "split", "env", "episode"]
    assert list(steps.columns[:5]) == lead and list(episodes.columns[:5]) == lead
    assert {"cav", "t_s"} <= set(steps.columns) and "cav" in episodes.columns
    assert not any("vehicle" in c for c in [*steps.columns, *episodes.columns])
    assert all(c.endswith(tuple(f"_from_{s}" for s in range(6))) for c in steps.columns if "_from" in c or "used" in c)
    assert sorted(steps.groupby(["method", "split"]).groups) == [
        ("acc", "test"), ("acc", "train"), ("path-cacc", "test"), ("path-cacc", "train")]
    per_group = steps.groupby(["method", "split"]).size()
    assert (per_group == 40 * 6).all()  # one episode of 40 steps x 6 vehicles each
    assert steps.groupby("run_id").ngroups == 2
    s_i = episodes.groupby(["method", "split"])["string_stability"].mean()
    assert len(s_i) == 4 and s_i.notna().all()
    assert set(episodes["cav"]) == {1, 2, 3, 4, 5} and set(steps["cav"]) == {0, 1, 2, 3, 4, 5}


def test_train_tensorboard_writes_the_exported_scalars_live(tmp_path, one_torch_thread):
    """dct train --tensorboard: event files under runs/<id>/tensorboard while it trains, read back by
    tensorboard's event reader, with the same tags, steps and values as `dct export --tensorboard`."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from dct.export import write_tensorboard
    from tests.helpers import run_cli
    from tests.test_train import TINY

    runs = tmp_path / "runs"
    res = run_cli("train", "recipes/quickstart.yaml", *TINY, "--max-steps", "200", "--tensorboard", "-q",
                  "--runs-dir", runs)
    assert res.exit_code == 0, res.output
    assert f"tensorboard --logdir {runs}" in res.output.replace("\n", "")
    (run_dir,) = [p for p in runs.iterdir() if p.is_dir()]
    live = EventAccumulator(str(run_dir / "tensorboard"))
    live.Reload()
    exported_folder, _ = write_tensorboard(run_dir, tmp_path / "tb", "run")
    exported = EventAccumulator(str(exported_folder))
    exported.Reload()
    tags = live.Tags()["scalars"]
    assert "episode/return_mean" in tags and any(t.startswith("losses/") for t in tags)
    assert all(e.value > 0 for e in live.Scalars("train/env_steps_per_s"))  # the throughput, live and exported
    assert sorted(tags) == sorted(exported.Tags()["scalars"])
    for tag in tags:
        assert [(e.step, e.value) for e in live.Scalars(tag)] == [(e.step, e.value) for e in exported.Scalars(tag)]
