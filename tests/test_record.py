"""MCAP recorder and reader: schema contract, round trip, tolerant reading of unfinished files."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import jsonschema
import numpy as np
import orjson
import pytest
from mcap.reader import make_reader

from dct.core.errors import DctError, LogCorrupt
from dct.record.batch import BATCH_SCHEMA, BATCH_TOPIC
from dct.record.messages import step_messages, train_update_message
from dct.record.reader import iter_messages, log_segments, read_log, read_run_logs
from dct.record.schemas import STEP_TOPICS, TOPICS, schema_name
from dct.record.writer import McapRecorder, NullRecorder, encode_step, encode_steps
from tests.helpers import make_arrays

STEP_NS = 100_000_000  # 0.1 s of simulation time


TRAIN_UPDATE = {
    "env_steps": 1000,
    "update": 7,
    "losses": {"actor": 0.5, "critic": 1.25},
    "alpha": 0.2,
    "prior_accuracy": None,
    "grad_norms": {"actor": 2.0},
}
EPISODE = {
    "env": 1,
    "episode": 3,
    "step": 10,
    "profile": "i80_0400_veh2139",
    "seed": 0,
    "length_steps": 10,
    "terminated": False,
    "returns": [-1.0, -2.5],
    "collisions": 0,
    "metrics": {"string_stability": [0.1, None]},
}


def write_log(path: Path, n_steps: int = 40, chunk_size: int = 1 << 20, **arrays_kw) -> None:
    with McapRecorder(
        path, {"id": "run-1", "seed": 0}, {"recipe.yaml": b"name: x\n"}, chunk_size=chunk_size
    ) as rec:
        for k in range(n_steps):
            rec.write_step(make_arrays(step=k, seed=k, **arrays_kw), k * STEP_NS)
        rec.write("/train/update", TRAIN_UPDATE, n_steps * STEP_NS)
        rec.write("/train/episode", EPISODE, n_steps * STEP_NS)
        rec.attach("checkpoint-40.pt", b"\x00weights", n_steps * STEP_NS)


def expected_step_messages(n_steps: int, **arrays_kw) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {t: [] for t in STEP_TOPICS}
    for k in range(n_steps):
        arrays = make_arrays(step=k, seed=k, **arrays_kw)
        for e in range(arrays.episode.shape[0]):
            for topic, msg in step_messages(arrays, e).items():
                out[topic].append(msg)
    return out


# ----------------------------------------------------------------------------- encoding
@pytest.mark.parametrize(
    "tweak",
    [
        {},
        {"sinr_db": None},
        {"active": np.array([False, True])},
        {"adjacency": np.zeros((2, 3, 3), dtype=np.int64)},
        {"position_m": np.array([[1.23456789, -0.0000004, 2.5e-7]] * 2, dtype=np.float32)},
        {
            "delay_ms": np.asfortranarray(make_arrays().delay_ms),
            "sinr_db": make_arrays().sinr_db.transpose(0, 2, 1),
        },
        {"safety_delta_mps2": np.array([[np.nan, 0.0, -1.2345678], [np.nan, -0.5, 0.0]])},
    ],
    ids=["full", "no-sinr", "one-env-inactive", "no-edges", "float32", "non-contiguous", "safety-delta"],
)
def test_encode_step_is_byte_identical_to_step_messages(tweak: dict) -> None:
    arrays = replace(make_arrays(), **tweak)
    active = range(2) if arrays.active is None else np.flatnonzero(arrays.active).tolist()
    expected = [(t, orjson.dumps(m)) for e in active for t, m in step_messages(arrays, e).items()]
    assert encode_step(arrays) == expected


def _block(n_steps: int, **tweak) -> list:
    steps = [replace(make_arrays(step=k, seed=k, n_envs=3), **tweak) for k in range(n_steps)]
    # a step whose second env is inactive, and one where it alone is: as evaluate logs a finished env
    steps[1] = replace(steps[1], active=np.array([True, False, True]))
    steps[2] = replace(steps[2], active=np.array([False, True, False]))
    return steps


@pytest.mark.parametrize("tweak", [{}, {"sinr_db": None}, {"adjacency": np.zeros((3, 3, 3), dtype=np.int8)}],
                         ids=["full", "no-sinr", "no-edges"])
def test_a_block_encodes_to_the_bytes_of_its_steps_one_by_one(tweak: dict) -> None:
    steps = _block(7, **tweak)
    assert encode_steps(steps) == [m for arrays in steps for m in encode_step(arrays)]


def test_a_block_whose_steps_repeat_their_partners_encodes_each_steps_own_adjacency() -> None:
    """Each distinct adjacency matrix of a block is written once and repeated: every step still gets
    its own matrix's rows and edges, as step_messages writes them."""
    a, b = np.zeros((2, 3, 3), dtype=np.int8), np.zeros((2, 3, 3), dtype=np.int8)
    a[0, 0, 1] = a[1, 1, 2] = 1
    b[0, 0, 1] = b[0, 0, 2] = b[1, 2, 1] = 1
    matrices = [a, b, a, a, np.zeros_like(a), b, a[::-1].copy()]
    steps = [replace(make_arrays(step=k, seed=k), adjacency=m) for k, m in enumerate(matrices)]
    expected = [(t, orjson.dumps(m)) for arrays in steps for e in range(2) for t, m in step_messages(arrays, e).items()]
    assert encode_steps(steps) == expected


def test_a_step_of_another_dtype_or_shape_starts_a_new_block_and_the_file_holds_every_step(tmp_path: Path) -> None:
    steps = [make_arrays(step=k, seed=k) for k in range(6)]
    steps[2] = replace(steps[2], position_m=steps[2].position_m.astype(np.float32))  # another dtype
    steps[4] = make_arrays(step=4, seed=4, n_envs=3)  # another shape (three envs)
    path = tmp_path / "log.mcap"
    with McapRecorder(path, {"id": "run-1"}, block_steps=4, json_envs=3) as rec:
        for k, arrays in enumerate(steps):
            rec.write_step(arrays, k * STEP_NS)
    expected = [orjson.loads(orjson.dumps(m)) for arrays in steps for e in range(arrays.episode.shape[0])
                for m in step_messages(arrays, e).values()]
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        got = [orjson.loads(m.data) for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]
    assert got == expected


def test_blocked_packed_writing_makes_the_file_the_per_step_writer_makes(tmp_path: Path, monkeypatch) -> None:
    from types import SimpleNamespace

    import mcap.writer

    import dct.record.writer as writer

    monkeypatch.setattr(writer.time, "time_ns", lambda: 1_700_000_000_000_000_000)
    # mcap's own chunks at the recorder's lz4 level, so that every byte can be compared
    monkeypatch.setattr(mcap.writer, "lz4", SimpleNamespace(frame=SimpleNamespace(compress=writer.compress_chunk)))
    steps = _block(230)  # 230 steps in blocks of 100, and a chunk boundary every few dozen steps
    files = {}
    for name, block_steps, packed in (("reference", 1, False), ("blocked", 100, True)):
        path = tmp_path / name / "log.mcap"
        path.parent.mkdir()
        rec = McapRecorder(path, {"id": "r"}, {"recipe.yaml": b"r"}, chunk_size=16 << 10, block_steps=block_steps)
        assert rec._sink._packed  # this mcap has the internals the packed path writes into
        rec._sink._packed = packed  # the reference: mcap's own add_message per message
        for k, arrays in enumerate(steps):
            rec.write_step(arrays, k * STEP_NS)
            if k == 150:  # another topic in the middle of a block: it lands after the steps before it
                rec.write("/train/update", {"env_steps": k, "update": 1, "losses": {"actor": 1.0}}, k * STEP_NS)
        rec.close()
        files[name] = path.read_bytes()
    assert len(files["blocked"]) > 100_000 and files["blocked"] == files["reference"]


def test_every_message_validates_against_its_registered_schema(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    write_log(log, n_steps=5)
    data = read_log(log)
    assert set(data.schemas) == set(TOPICS)
    for topic, items in data.messages.items():
        validator = jsonschema.Draft202012Validator(data.schemas[topic])
        for _, msg in items:
            validator.validate(msg)
    # The NaNs arrived as masks and sentinels, and the schemas would refuse a wrong type.
    state = data.topic("/platoon/state")[0]
    assert state["has_predecessor"] == [False, True, True] and state["gap_m"][0] == 0.0
    assert None not in state["gap_m"]
    assert data.topic("/train/episode")[0]["metrics"]["string_stability"] == {
        "value": [0.1, 0.0],
        "defined": [True, False],
    }
    assert "prior_accuracy" not in data.topic("/train/update")[0]
    bad = {**state, "speed_mps": ["fast", 1.0, 2.0]}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, data.schemas["/platoon/state"])


def test_official_mcap_reader_sees_dct_schemas_and_every_message(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    write_log(log, n_steps=30, chunk_size=4096)
    with open(log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        seen = [
            (schema.name, schema.encoding, channel.topic, channel.message_encoding)
            for schema, channel, _ in reader.iter_messages()
        ]
    assert summary.statistics.chunk_count > 5
    assert {s[2] for s in seen} == {*TOPICS, BATCH_TOPIC}
    assert all(
        name == schema_name(topic) and enc == "jsonschema" and menc == "json"
        for name, enc, topic, menc in seen if topic != BATCH_TOPIC
    )
    assert {s for s in seen if s[2] == BATCH_TOPIC} == {(BATCH_SCHEMA, "protobuf", BATCH_TOPIC, "protobuf")}
    # env 0 as four JSON messages a step, env 1 in the step's one batch message
    assert len(seen) == 30 * (4 + 1) + 2


# ----------------------------------------------------------------------------- round trip
def test_round_trip_messages_attachments_metadata(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    with McapRecorder(
        log,
        {"id": "run-1", "seed": 7, "versions": {"numpy": "2"}},
        {"recipe.yaml": b"a: 1\n"},
        chunk_size=2048,
    ) as rec:
        assert rec.partial_path.exists() and not log.exists()
        for k in range(25):
            rec.write_step(make_arrays(step=k, seed=k), k * STEP_NS)
        rec.attach("checkpoint-10.pt", b"old", 10 * STEP_NS)
        rec.attach("checkpoint-10.pt", b"new", 11 * STEP_NS)
        rec.write("/train/update", TRAIN_UPDATE, 25 * STEP_NS)
    assert log.exists() and not rec.partial_path.exists()

    data = read_log(log)
    assert data.complete and data.recovered is None
    expected = expected_step_messages(25)
    for topic in STEP_TOPICS:
        assert [m for _, m in data.messages[topic]] == expected[topic]
        times = [t for t, _ in data.messages[topic]]
        assert times == sorted(times) and times[0] == 0 and times[-1] == 24 * STEP_NS
    assert data.messages["/train/update"] == [(25 * STEP_NS, train_update_message(TRAIN_UPDATE))]
    assert data.attachments == {"recipe.yaml": b"a: 1\n", "checkpoint-10.pt": b"new"}
    assert data.metadata == {
        "run": {"id": "run-1", "seed": "7", "versions": '{"numpy":"2"}'},
        "log": {"schema_version": "2", "time_base_ns": "0"},
    }

    only = read_log(log, topics=["/comm/adjacency"])
    assert list(only.messages) == ["/comm/adjacency"]
    streamed = [(t, msg) for t, _, msg in iter_messages(log, ["/comm/delay"])]
    assert streamed == [("/comm/delay", m) for m in expected["/comm/delay"]]


def test_close_is_idempotent_and_context_manager_finishes_on_error(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    with pytest.raises(KeyboardInterrupt), McapRecorder(log, {}) as rec:
        rec.write_step(make_arrays(), 0)
        raise KeyboardInterrupt
    rec.close()
    assert read_log(log).complete
    with pytest.raises(DctError, match="closed"):
        rec.write_step(make_arrays(), STEP_NS)


def test_log_time_going_backwards_raises(tmp_path: Path) -> None:
    with McapRecorder(tmp_path / "log.mcap", {}) as rec:
        rec.write_step(make_arrays(), 5 * STEP_NS)
        rec.write_step(make_arrays(), 5 * STEP_NS)  # equal is fine: envs share a step
        rec.write("/train/update", TRAIN_UPDATE, 0)  # each topic has its own clock
        with pytest.raises(DctError, match="backwards"):
            rec.write_step(make_arrays(), 4 * STEP_NS)
        with pytest.raises(DctError, match="backwards"):
            rec.write("/platoon/state", step_messages(make_arrays(), 0)["/platoon/state"], STEP_NS)
        with pytest.raises(DctError, match="unknown topic"):
            rec.write("/nope", {}, 10 * STEP_NS)


def test_recorder_never_clobbers_a_log(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    write_log(log, n_steps=1)
    with pytest.raises(DctError, match="already exists"):
        McapRecorder(log, {})
    crashed = tmp_path / "log-001.mcap"
    (tmp_path / "log-001.mcap.partial").write_bytes(b"left by a crash")
    with pytest.raises(DctError, match="already exists"):
        McapRecorder(crashed, {})
    assert (tmp_path / "log-001.mcap.partial").read_bytes() == b"left by a crash"


def test_null_recorder_has_the_same_face() -> None:
    public = {n for n in dir(McapRecorder) if not n.startswith("_")}
    assert public <= {n for n in dir(NullRecorder) if not n.startswith("_")}
    with NullRecorder() as rec:
        rec.write_step(make_arrays(), 0)
        rec.write("/train/update", TRAIN_UPDATE, 0)
        rec.attach("x", b"", 0)


# ----------------------------------------------------------------------------- unfinished files
def _assert_prefix(partial: dict[str, list[tuple[int, dict]]], full: dict[str, list[dict]]) -> int:
    """Each topic's recovered messages are the first ones written; returns how many there are."""
    n = 0
    for topic, items in partial.items():
        assert [m for _, m in items] == full[topic][: len(items)]
        n += len(items)
    return n


def test_truncated_log_reads_up_to_its_last_complete_chunk(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    write_log(log, n_steps=60, chunk_size=2048)
    full = {topic: [m for _, m in items] for topic, items in read_log(log).messages.items()}
    with open(log, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 6
    cut_chunk = chunks[len(chunks) // 2]
    blob = log.read_bytes()
    results = []
    for cut in (cut_chunk.chunk_start_offset, cut_chunk.chunk_start_offset + cut_chunk.chunk_length // 2):
        cut_path = tmp_path / f"cut-{cut}.mcap"
        cut_path.write_bytes(blob[:cut])
        data = read_log(cut_path)
        assert not data.complete
        assert data.recovered is not None and f"in {len(chunks) // 2} chunks" in data.recovered
        assert "cut short or damaged" in data.recovered
        n = _assert_prefix(data.messages, full)
        assert 0 < n < sum(len(v) for v in full.values())
        assert data.attachments["recipe.yaml"] == b"name: x\n" and data.metadata["run"]["id"] == "run-1"
        results.append(data.messages)
    assert results[0] == results[1]  # half a chunk adds nothing


def test_corrupt_chunk_stops_the_scan(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    write_log(log, n_steps=40, chunk_size=2048)
    with open(log, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    blob = bytearray(log.read_bytes())
    bad = chunks[2]
    blob[bad.chunk_start_offset + bad.chunk_length - 10] ^= 0xFF  # inside its compressed data
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(blob))
    data = read_log(damaged)
    assert not data.complete and "in 2 chunks" in data.recovered


def test_partial_file_of_a_live_recorder_is_readable(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    chunk_size = 2048
    block_steps = 10
    rec = McapRecorder(log, {"id": "run-1"}, {"recipe.yaml": b"r"}, chunk_size=chunk_size, block_steps=block_steps)
    n_steps = 55
    for k in range(n_steps):
        rec.write_step(make_arrays(step=k, seed=k), k * STEP_NS)
    crashed = tmp_path / "copy" / "log.mcap.partial"
    crashed.parent.mkdir()
    shutil.copyfile(rec.partial_path, crashed)  # what a killed process would leave
    rec.close()

    data = read_log(crashed)
    assert not data.complete
    assert data.recovered.startswith("log.mcap.partial is unfinished: recovered ")
    n = _assert_prefix(data.messages, expected_step_messages(n_steps))
    smallest_record = 31 + min(len(b) for _, b in encode_step(make_arrays()))
    # Only the chunk still being filled and the block of steps not yet encoded (5 steps here) are lost:
    # every finished chunk already reached the file.
    pending = (n_steps % block_steps) * 8
    assert n_steps * 8 - pending - chunk_size // smallest_record <= n <= n_steps * 8 - pending
    assert data.attachments == {"recipe.yaml": b"r"} and data.metadata["run"] == {"id": "run-1"}


def test_unreadable_files_raise_log_corrupt(tmp_path: Path) -> None:
    garbage = tmp_path / "log.mcap"
    garbage.write_bytes(b"not an mcap file at all")
    with pytest.raises(LogCorrupt, match="not an MCAP file"):
        read_log(garbage)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(LogCorrupt):
        read_log(empty)
    with pytest.raises(LogCorrupt):
        read_log(tmp_path / "missing.mcap")
    with pytest.raises(LogCorrupt, match="no log.mcap"):
        read_run_logs(tmp_path / "nothing-here")


# ----------------------------------------------------------------------------- run segments
def test_read_run_logs_merges_segments_in_order(tmp_path: Path) -> None:
    first, second = tmp_path / "log.mcap", tmp_path / "log-001.mcap"
    with McapRecorder(first, {"id": "r", "segment": 0}, {"checkpoint-1.pt": b"one"}) as rec:
        for k in range(3):
            rec.write_step(make_arrays(step=k, seed=k), k * STEP_NS)
    with McapRecorder(second, {"id": "r", "segment": 1}, {"checkpoint-1.pt": b"two"}) as rec:
        for k in range(3, 5):
            rec.write_step(make_arrays(step=k, seed=k), k * STEP_NS)
    live = McapRecorder(tmp_path / "log-002.mcap", {"id": "r", "segment": 2}, {"checkpoint-2.pt": b"x"})
    (tmp_path / "notes.txt").write_text("not a segment")
    assert [p.name for p in log_segments(tmp_path)] == ["log.mcap", "log-001.mcap", "log-002.mcap.partial"]

    data = read_run_logs(tmp_path)
    times = [t for t, _ in data.messages["/platoon/state"]]
    assert times == [k * STEP_NS for k in range(5) for _ in range(2)]
    assert data.attachments == {"checkpoint-1.pt": b"two", "checkpoint-2.pt": b"x"}
    assert data.metadata["run"]["segment"] == "2"
    assert not data.complete and "log-002.mcap.partial is unfinished" in data.recovered
    live.close()
    done = read_run_logs(tmp_path)
    assert done.complete and done.recovered is None


# ----------------------------------------------------------------------------- /platoon/batch
def _batched_steps(n_steps: int = 12, n_envs: int = 4) -> list:
    """Steps of a vector env whose values are already at the logs' precision (6 decimals, delays 3,
    SINR 2), with the safety layer's field, and envs dropping out as evaluate marks finished ones."""
    steps = []
    for k in range(n_steps):
        a = make_arrays(n_envs=n_envs, step=k, seed=k)
        rounded = {name: np.round(getattr(a, name), 6) for name in (
            "position_m", "speed_mps", "accel_mps2", "command_mps2", "gap_m", "spacing_error_m", "speed_error_mps",
            "reward")}
        safety = np.round(np.random.default_rng(k).uniform(-2, 0, (n_envs, 3)), 6)
        safety[:, 0] = np.nan
        steps.append(replace(a, **rounded, t_s=np.round(a.t_s, 6), delay_ms=np.round(a.delay_ms, 3),
                             sinr_db=np.round(a.sinr_db, 2), safety_delta_mps2=safety,
                             episode=np.arange(n_envs) + 10 * k, step=np.full(n_envs, 1000 + k)))
    steps[3] = replace(steps[3], active=np.array([True, False, True, True]))
    steps[4] = replace(steps[4], active=np.array([True, False, False, False]))  # the watched env alone
    steps[5] = replace(steps[5], active=np.array([False, False, False, True]))
    return steps


def _write_steps(path: Path, steps: list, **kw) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with McapRecorder(path, {"id": "r"}, chunk_size=4096, **kw) as rec:
        for k, arrays in enumerate(steps):
            rec.write_step(arrays, k * STEP_NS)
    return path


def test_batch_reads_back_exactly_the_recorded_arrays(tmp_path: Path) -> None:
    from dct.record.batch import Batch

    steps = _batched_steps()
    log = _write_steps(tmp_path / "log.mcap", steps)
    batches = read_log(log, [BATCH_TOPIC]).messages[BATCH_TOPIC]
    # one message per step that has an active env besides the watched env 0 (step 4 has none)
    assert [t // STEP_NS for t, _ in batches] == [k for k in range(len(steps)) if k != 4]
    for (_, batch), k in zip(batches, (k for k in range(len(steps)) if k != 4), strict=True):
        assert isinstance(batch, Batch)
        arrays = steps[k]
        rows = np.arange(1, 4) if arrays.active is None else np.flatnonzero(arrays.active[1:]) + 1
        assert batch.env.tolist() == rows.tolist()
        for name, got in batch.arrays.__dict__.items():
            if name == "active":
                assert got is None
                continue
            want = np.asarray(getattr(arrays, name))[rows]
            assert got.shape == want.shape, name
            assert np.array_equal(got, want, equal_nan=got.dtype.kind == "f"), name  # bit for bit, NaN as NaN


def test_batch_rows_read_as_the_json_messages_an_all_json_log_holds(tmp_path: Path) -> None:
    """Envs 1.. in /platoon/batch, or all four envs as JSON: every reader sees the same messages."""
    steps = _batched_steps()
    batched = _write_steps(tmp_path / "b" / "log.mcap", steps)
    json_only = _write_steps(tmp_path / "j" / "log.mcap", steps, json_envs=4)
    assert BATCH_TOPIC in read_log(batched, ()).schema_names
    assert BATCH_TOPIC not in read_log(json_only, ()).schema_names
    assert read_log(batched).messages == read_log(json_only).messages
    wanted = ["/platoon/state", "/comm/adjacency"]
    assert list(iter_messages(batched, wanted)) == list(iter_messages(json_only, wanted))
    # raw values too, not only what the JSON rounding leaves: the unrounded arrays read the same way
    raw = [make_arrays(n_envs=3, step=k, seed=k) for k in range(5)]
    a = _write_steps(tmp_path / "rb" / "log.mcap", raw)
    b = _write_steps(tmp_path / "rj" / "log.mcap", raw, json_envs=3)
    assert read_log(a).messages == read_log(b).messages


def test_episodes_of_a_batched_log_equal_those_of_an_all_json_log(tmp_path: Path) -> None:
    from dataclasses import fields

    from dct.analysis.episodes import episodes_from_messages, episodes_from_run

    steps = _batched_steps()
    _write_steps(tmp_path / "b" / "log.mcap", steps)
    _write_steps(tmp_path / "j" / "log.mcap", steps, json_envs=4)
    batched, json_only = episodes_from_run(tmp_path / "b"), episodes_from_run(tmp_path / "j")
    via_dicts = episodes_from_messages(read_run_logs(tmp_path / "b").messages)
    assert [(t.env, t.episode) for t in batched] == [(t.env, t.episode) for t in json_only]
    assert len(batched) == sum(4 if s.active is None else int(s.active.sum()) for s in steps)
    for x, y, z in zip(batched, json_only, via_dicts, strict=True):
        for f in fields(x):
            u, v, w = getattr(x, f.name), getattr(y, f.name), getattr(z, f.name)
            if isinstance(u, np.ndarray):
                assert u.dtype == v.dtype == w.dtype, f.name
                assert np.array_equal(u, v, equal_nan=True) and np.array_equal(u, w, equal_nan=True), f.name
            else:
                assert u == v == w, f.name


def test_batch_decodes_with_its_own_schema_as_any_protobuf_reader_would(tmp_path: Path) -> None:
    """What Foxglove does with the channel: decode with the FileDescriptorSet in the file; it must see
    the same numbers dct does, and nothing dct's hand-made encoding adds or leaves out."""
    from dct.record.batch import decode_batch
    from dct.record.protobuf import message_class

    log = _write_steps(tmp_path / "log.mcap", _batched_steps())
    with open(log, "rb") as f:
        seen = list(make_reader(f).iter_messages(topics=[BATCH_TOPIC]))
    assert seen
    for schema, _, message in seen:
        decoded = message_class(schema.name, schema.data).FromString(message.data)
        assert decoded.SerializeToString() == message.data
        batch = decode_batch(message.data)
        rows, n = batch.env.shape[0], decoded.n_vehicles
        assert list(decoded.env) == batch.env.tolist() and n == 3
        speed = np.array(decoded.speed_mps).reshape(rows, n)
        delay = np.array(decoded.delay_ms).reshape(rows, n, n)  # [row][sender][receiver]
        assert np.array_equal(speed, batch.arrays.speed_mps)
        assert np.array_equal(delay, batch.arrays.delay_ms, equal_nan=True)


@pytest.mark.parametrize("damage", ["cut", "garbage", "no-env"])
def test_a_damaged_batch_message_raises_log_corrupt(damage: str) -> None:
    from dct.record.batch import decode_batch, encode_batches

    data = encode_batches([make_arrays(n_envs=3)], 1)[0]
    bad = {"cut": data[: len(data) // 2], "garbage": b"\x0f\xff\xff", "no-env": data[data.index(b"\x1a"):]}[damage]
    with pytest.raises(LogCorrupt, match="/platoon/batch"):
        decode_batch(bad)


def test_old_zstd_logs_still_read(tmp_path: Path) -> None:
    """Logs written before /platoon/batch: every env as JSON, zstd chunks."""
    from mcap.writer import CompressionType

    import dct.record.writer as writer

    steps = [make_arrays(n_envs=3, step=k, seed=k) for k in range(8)]
    new = _write_steps(tmp_path / "new" / "log.mcap", steps, json_envs=3)
    old = tmp_path / "old" / "log.mcap"
    old.parent.mkdir()
    real = writer.Writer
    with pytest.MonkeyPatch.context() as mp:  # the writer as it was: zstd chunks
        mp.setattr(writer, "Writer", lambda *a, **kw: real(*a, **{**kw, "compression": CompressionType.ZSTD}))
        _write_steps(old, steps, json_envs=3)
    assert b"zstd" in old.read_bytes() and b"zstd" not in new.read_bytes()
    assert read_log(old).messages == read_log(new).messages


def test_bools_a_kernel_left_as_other_nonzero_bytes_are_written_as_protobuf_bools() -> None:
    """numpy copies a bool array's bytes as they are; a compiled kernel or a uint8 view may leave 2s."""
    from dct.record.batch import BATCH_SCHEMA, decode_batch, encode_batches, file_descriptor_set
    from dct.record.protobuf import message_class

    a = make_arrays(n_envs=3)
    odd = replace(a, dropped=(a.dropped.view(np.uint8) * 2).view(bool), collided=np.array([True, True, False]))
    data = encode_batches([odd], 1)[0]
    assert message_class(BATCH_SCHEMA, file_descriptor_set()).FromString(data).SerializeToString() == data
    assert np.array_equal(decode_batch(data).arrays.dropped, a.dropped[1:])
