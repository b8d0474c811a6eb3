"""Episode grouping from log messages, the communication heatmap, run comparison and PNG figures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rich.console import Console

from dct.analysis import compare, episodes, heatmap, plots
from dct.analysis.episodes import episodes_from_messages
from dct.analysis.metrics import run_metrics
from dct.core.errors import LogCorrupt
from dct.core.step_arrays import StepArrays
from dct.record.messages import step_messages

N = 3
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def step_arrays(episode, step, value, adjacency=None) -> StepArrays:
    """Two envs; every float field of env e at this vector step equals value[e] (leader fields NaN)."""
    E = 2
    v = np.asarray(value, dtype=float)[:, None] * np.ones((E, N))
    follower = v.copy()
    follower[:, 0] = np.nan
    delay = np.repeat(v[:, :, None], N, axis=2)
    delay[:, 0, 1] = np.nan  # nothing held from the leader at CAV1
    adj = np.zeros((E, N, N), int) if adjacency is None else adjacency
    return StepArrays(
        episode=np.asarray(episode),
        step=np.asarray(step),
        t_s=0.1 * (np.asarray(step) + 1),
        position_m=v,
        speed_mps=v + 1,
        accel_mps2=v * 0,
        command_mps2=v * 0,
        gap_m=follower,
        spacing_error_m=follower,
        speed_error_mps=follower,
        reward=-follower,
        collided=np.array([False, value[1] >= 104]),
        delay_ms=delay,
        dropped=np.eye(N, dtype=bool)[None].repeat(E, 0),
        adjacency=adj,
    )


def build_log():
    """env 0: episode 0 (steps 0-2) then episode 1 (steps 0-1); env 1: episode 3 (steps 0-4), interleaved."""
    messages: dict[str, list] = {
        t: [] for t in ("/platoon/state", "/comm/delay", "/comm/drop", "/comm/adjacency")
    }
    t_ns = 0
    for k in range(5):
        ep0, st0 = (0, k) if k < 3 else (1, k - 3)
        arrays = step_arrays([ep0, 3], [st0, k], [float(k), 100.0 + k])
        for e in range(2):
            for topic, msg in step_messages(arrays, e).items():
                if topic == "/comm/adjacency" and e == 1 and k == 2:
                    continue  # a lost comm message must not shift the others
                messages[topic].append((t_ns, msg))
            t_ns += 1
    messages["/train/episode"] = [
        (t_ns, {"env": 0, "episode": 0, "step": 3, "profile": "i80_0400_veh2139", "seed": 7, "length_steps": 3,
                "terminated": False, "returns": [0.0, 0.0], "collisions": 0, "metrics": {}, "env_steps": 6}),
    ]  # fmt: skip
    return messages


def test_episodes_grouped_by_env_and_episode_in_log_order():
    traces = episodes_from_messages(build_log())
    assert [(t.env, t.episode) for t in traces] == [(0, 0), (1, 3), (0, 1)]
    a, b, c = traces
    np.testing.assert_array_equal(a.position_m[:, 0], [0, 1, 2])
    np.testing.assert_array_equal(b.position_m[:, 2], [100, 101, 102, 103, 104])
    np.testing.assert_array_equal(c.speed_mps[:, 1], [4, 5])
    np.testing.assert_array_equal(c.step, [0, 1])
    np.testing.assert_allclose(b.t_s, [0.1, 0.2, 0.3, 0.4, 0.5])
    assert a.gap_m.shape == (3, N) and np.isnan(a.gap_m[:, 0]).all()  # null -> NaN
    np.testing.assert_array_equal(b.reward[:, 1], [-100, -101, -102, -103, -104])
    np.testing.assert_array_equal(b.collided, [False, False, False, False, True])
    assert b.delay_ms.shape == (5, N, N) and np.isnan(b.delay_ms[:, 0, 1]).all()
    assert b.delay_ms[3, 2, 2] == pytest.approx(103)
    assert a.dropped[0].tolist() == np.eye(N, dtype=bool).tolist()
    # profile/seed come from the matching /train/episode summary
    assert (a.profile, a.seed) == ("i80_0400_veh2139", 7)
    assert (b.profile, b.seed) == (None, None)
    # the missing adjacency message (env 1, step 2) is marked, the rest stay aligned
    np.testing.assert_array_equal(b.adjacency_logged, [True, True, False, True, True])
    assert a.adjacency_logged.all()


def test_stream_in_small_batches_equals_messages(monkeypatch):
    messages = build_log()
    expected = episodes_from_messages(messages)
    monkeypatch.setattr(episodes, "_BATCH", 3)  # batches end mid-episode and mid-step
    items = sorted(((t, ns, m) for t, msgs in messages.items() for ns, m in msgs), key=lambda x: x[1])
    for got in (episodes.episodes_from_stream(items), episodes_from_messages(messages)):
        assert [(t.env, t.episode) for t in got] == [(t.env, t.episode) for t in expected]
        for a, b in zip(got, expected, strict=True):
            for name in ("position_m", "gap_m", "delay_ms", "dropped", "adjacency", "adjacency_logged"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
            assert (a.profile, a.seed) == (b.profile, b.seed)


def test_skipped_topics_are_marked_not_logged():
    (a, *_) = episodes_from_messages(build_log(), topics=("/comm/adjacency",))
    assert np.isnan(a.delay_ms).all() and not a.dropped.any()
    assert a.adjacency_logged.all()


def test_inconsistent_vehicle_count_is_log_corrupt():
    messages = build_log()
    messages["/comm/drop"][0][1]["rows"] = [{"dropped": [False] * 2}] * 2
    with pytest.raises(LogCorrupt):
        episodes_from_messages(messages)


def test_episodes_from_empty_log():
    assert episodes_from_messages({}) == []


def adjacency_log(patterns):
    """One env, one episode; step k uses adjacency patterns[k] (N x N, [sender][receiver])."""
    messages: dict[str, list] = {
        t: [] for t in ("/platoon/state", "/comm/delay", "/comm/drop", "/comm/adjacency")
    }
    for k, pattern in enumerate(patterns):
        adj = np.stack([pattern, pattern])
        for topic, msg in step_messages(step_arrays([0, 0], [k, k], [k, k], adj), 0).items():
            messages[topic].append((k, msg))
    return messages


PRED = np.array([[0, 1, 0], [0, 0, 1], [0, 0, 0]])  # leader -> CAV1, CAV1 -> CAV2
LEAD2 = PRED + np.array([[0, 0, 1], [0, 0, 0], [0, 0, 0]])  # plus leader -> CAV2


def test_communication_frequency_known_pattern():
    traces = episodes_from_messages(adjacency_log([PRED, LEAD2, PRED, LEAD2]))
    freq = heatmap.communication_frequency(traces)
    assert np.isnan(freq[:, 0]).all()  # the leader as receiver is not observable
    assert freq[0, 1] == 1.0 and freq[1, 2] == 1.0
    assert freq[0, 2] == 0.5  # sender 0 -> receiver 2 half the time, not the transpose
    assert freq[2, 1] == 0.0 and freq[2, 2] == 0.0


def test_communication_frequency_weights_steps_and_skips_unlogged():
    many = episodes_from_messages(adjacency_log([LEAD2] * 4))
    few = episodes_from_messages(adjacency_log([PRED] * 2))
    assert heatmap.communication_frequency(many + few)[0, 2] == pytest.approx(4 / 6)
    messages = adjacency_log([LEAD2, PRED, PRED])
    messages["/comm/adjacency"] = messages["/comm/adjacency"][:1]
    assert heatmap.communication_frequency(episodes_from_messages(messages))[0, 2] == 1.0


def test_render_terminal_shows_labels_values_and_grey_leader_column():
    freq = heatmap.communication_frequency(episodes_from_messages(adjacency_log([PRED, LEAD2])))
    console = Console(record=True, width=120, color_system="truecolor")
    console.print(heatmap.render_terminal(freq))
    text = console.export_text()
    assert "Leader" in text and "CAV2" in text
    assert "0.50" in text and "1.00" in text and "—" in text


def fake_run(s, g):
    return {
        "cavs": [f"CAV{i + 1}" for i in range(len(s))],
        "metrics": {
            "string_stability": {"mean": s, "ci95": [0.01] * len(s), "n": [3] * len(s)},
            "comfort": {"mean": g, "ci95": [None] * len(g), "n": [1] * len(g)},
        },
    }


RUNS = [
    ("dwoc", fake_run([0.1, 0.3, 0.2], [0.8, 0.5, 0.6])),
    ("cacc", fake_run([0.2, 0.2, 0.2], [0.7, 0.6, None])),
]


def test_compare_best_value_direction_and_ties():
    data = compare.compare_data(RUNS)
    assert data["cavs"] == ["CAV1", "CAV2", "CAV3"]
    assert data["metrics"]["string_stability"]["best"] == [[0], [1], [0, 1]]  # lower is better; tie
    assert data["metrics"]["comfort"]["best"] == [[0], [1], [0]]  # higher is better; None skipped
    assert data["metrics"]["comfort"]["rows"][1]["mean"] == [0.7, 0.6, None]


def test_compare_table_bolds_best_cells():
    table = compare.compare_table(RUNS)
    assert [c.header for c in table.columns] == ["Metric", "Run", "CAV1", "CAV2", "CAV3"]
    cav1 = list(table.columns[2].cells)
    assert [str(c) for c in cav1] == ["0.100 ± 0.010", "0.200 ± 0.010", "0.800", "0.700"]
    assert [c.style for c in cav1] == ["bold", "", "bold", ""]
    assert [c.style for c in table.columns[3].cells] == ["", "bold", "", "bold"]


def assert_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 2000


@pytest.mark.slow
def test_pngs_are_written(tmp_path):
    traces = episodes_from_messages(build_log())
    freq = heatmap.communication_frequency(traces)
    assert_png(heatmap.heatmap_png(freq, tmp_path / "figs" / "heatmap.png", "test"))
    rm = run_metrics(traces)
    assert_png(plots.metric_bars_png([("a", rm), ("b", rm)], tmp_path / "bars.png"))
    assert_png(plots.traces_png([("a", traces[0]), ("b", traces[1])], tmp_path / "traces.png"))
    summaries = [{"env_steps": 600 * k, "returns": [-k, -2.0 * k]} for k in range(10)]
    assert_png(plots.reward_curve_png([("a", summaries)], tmp_path / "reward.png"))


def test_reward_curve_data_and_smoothing():
    steps, ret = plots.reward_curve_data(
        [{"env_steps": 20, "returns": [1, 3]}, {"env_steps": 10, "returns": [0]}]
    )
    np.testing.assert_array_equal(steps, [10, 20])
    np.testing.assert_array_equal(ret, [0, 2])
    sm = plots.smooth(np.array([1.0, 3.0, np.nan, 5.0]), 2)
    np.testing.assert_allclose(sm, [1.0, 2.0, 3.0, 5.0])
    assert math.isnan(plots.smooth(np.array([np.nan]), 3)[0])


def test_episodes_from_run_reads_recorded_segments(tmp_path):
    writer = pytest.importorskip("dct.record.writer")
    messages = build_log()
    expected = episodes_from_messages(messages)
    items = sorted(((t, ns, m) for t, msgs in messages.items() for ns, m in msgs), key=lambda x: x[1])
    with writer.McapRecorder(tmp_path / "log.mcap", {"id": "test"}) as rec:
        for topic, ns, msg in items:
            rec.write(topic, msg, ns)
    got = episodes.episodes_from_run(tmp_path)
    assert [(t.env, t.episode, t.profile) for t in got] == [(t.env, t.episode, t.profile) for t in expected]
    np.testing.assert_array_equal(got[1].position_m, expected[1].position_m)
    np.testing.assert_array_equal(got[1].adjacency_logged, expected[1].adjacency_logged)
    with pytest.raises(LogCorrupt):
        episodes.episodes_from_run(tmp_path / "missing")
