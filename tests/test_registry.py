"""The runs/ registry: atomic run folders, ids that never escape runs/, status, listing, lookup."""

from __future__ import annotations

import datetime as dt
import json
import multiprocessing as mp
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from dct import registry
from dct.core.errors import AmbiguousRunId, DctError, RunNotFound
from dct.registry import create_run, default_runs_dir, find_run, list_runs
from dct.registry import runs as registry_runs

ID_PATTERN = re.compile(r"^\d{8}-\d{6}-quick-s3-[0-9a-f]{6}$")


def _new(runs: Path, recipe: str = "quick", seed: int = 3, kind: str = "train", **kw) -> registry.Run:
    return create_run(
        runs, recipe, seed, kind, recipe_text=f"name: {recipe}\n", resolved_text="resolved\n", **kw
    )


def _create_at_barrier(runs_dir: str, barrier, queue, first_id: str) -> None:
    """Child process: both children first draw the same id, so they really race for one folder."""
    draw = registry_runs.new_run_id
    drawn = iter([first_id])
    registry_runs.new_run_id = lambda *a: next(drawn, None) or draw(*a)
    barrier.wait()
    run = create_run(Path(runs_dir), "quick", 3, "train", "name: quick\n", "resolved\n")
    queue.put(run.id)


@pytest.mark.slow
def test_two_processes_at_the_same_moment_get_distinct_complete_folders(tmp_path: Path) -> None:
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(2), ctx.Queue()
    same = "20260101-000000-quick-s3-000000"
    procs = [
        ctx.Process(target=_create_at_barrier, args=(str(tmp_path), barrier, queue, same)) for _ in range(2)
    ]
    for p in procs:
        p.start()
    ids = [queue.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    assert len(set(ids)) == 2 and same in ids and all(ID_PATTERN.match(i) for i in ids)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(ids)  # no .tmp-* left behind
    for run_id in ids:
        folder = tmp_path / run_id
        assert {p.name for p in folder.iterdir()} == {"run.json", "recipe.yaml", "resolved.yaml"}
        assert json.loads((folder / "run.json").read_text())["id"] == run_id


def test_id_collision_retries_without_touching_the_existing_run(tmp_path: Path, monkeypatch) -> None:
    first = _new(tmp_path)
    ids = iter([first.id, first.id, "20260101-000000-quick-s3-abcdef"])
    monkeypatch.setattr(registry_runs, "new_run_id", lambda *a: next(ids))
    second = _new(tmp_path, tags={"who": "second"})
    assert second.id == "20260101-000000-quick-s3-abcdef"
    assert json.loads((first.dir / "run.json").read_text()) == first.info
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_run_json_records_provenance(tmp_path: Path) -> None:
    run = _new(tmp_path / "runs", parent="some-train-run", tags={"sweep": "loss"})
    assert (tmp_path / "runs").is_dir()  # created on first use
    info = json.loads((run.dir / "run.json").read_text())
    assert info["status"] == "running" and info["kind"] == "train" and info["parent"] == "some-train-run"
    assert info["seed"] == 3 and info["recipe"] == "quick" and info["tags"] == {"sweep": "loss"}
    assert info["pid"] == os.getpid() and info["ended"] is None
    assert info["versions"]["python"] == sys.version.split()[0] and info["versions"]["numpy"]
    assert set(info["git"]) == {"commit", "dirty"}
    if info["git"]["commit"] is not None:  # the tests run from a git checkout
        assert re.fullmatch(r"[0-9a-f]{40}", info["git"]["commit"]) and isinstance(info["git"]["dirty"], bool)
    assert (run.dir / "recipe.yaml").read_text() == "name: quick\n"
    assert (run.dir / "resolved.yaml").read_text() == "resolved\n"
    assert run.log_path == run.dir / "log.mcap"


def test_git_state_without_git_is_null(monkeypatch) -> None:
    monkeypatch.setenv("PATH", "/nonexistent")
    assert registry.git_state() == {"commit": None, "dirty": None}


def test_bad_kind_or_recipe_name_creates_nothing(tmp_path: Path) -> None:
    with pytest.raises(DctError):
        _new(tmp_path, kind="bogus")
    with pytest.raises(DctError):
        _new(tmp_path, recipe="../escape")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- lookup
def test_find_run_by_exact_id_and_unique_prefix(tmp_path: Path, monkeypatch) -> None:
    ids = iter(
        [
            "20260101-000000-quick-s3-aaaaaa",
            "20260101-000000-quick-s3-aabbbb",
            "20260102-000000-other-s0-cccccc",
        ]
    )
    monkeypatch.setattr(registry_runs, "new_run_id", lambda *a: next(ids))
    a, b, c = _new(tmp_path), _new(tmp_path), _new(tmp_path, recipe="other", seed=0)
    assert find_run(tmp_path, a.id).dir == a.dir
    assert find_run(tmp_path, "20260102").id == c.id
    assert find_run(tmp_path, "20260101-000000-quick-s3-aab").id == b.id
    with pytest.raises(AmbiguousRunId) as err:
        find_run(tmp_path, "20260101")
    assert a.id in str(err.value) and b.id in str(err.value) and c.id not in str(err.value)
    with pytest.raises(RunNotFound, match="no run matches 'zzz'"):
        find_run(tmp_path, "zzz")


def test_ambiguous_prefix_lists_at_most_ten(tmp_path: Path, monkeypatch) -> None:
    ids = iter(f"20260101-000000-quick-s3-{k:06x}" for k in range(12))
    monkeypatch.setattr(registry_runs, "new_run_id", lambda *a: next(ids))
    for _ in range(12):
        _new(tmp_path)
    with pytest.raises(AmbiguousRunId, match="matches 12 runs") as err:
        find_run(tmp_path, "2026")
    assert str(err.value).count("20260101-") == 10 and "and 2 more" in str(err.value)


@pytest.mark.parametrize("bad", ["../x", "a/b", "a\\b", ".hidden", "..", ".", "", "/etc", "x y", "~root"])
def test_path_like_ids_are_refused(tmp_path: Path, bad: str) -> None:
    runs = tmp_path / "runs"
    runs.mkdir()
    # a perfectly good run folder just outside runs/ must stay out of reach
    outside = tmp_path / "x"
    outside.mkdir()
    (outside / "run.json").write_text(json.dumps({"id": "x", "status": "done"}))
    with pytest.raises(RunNotFound, match="not a run id"):
        find_run(runs, bad)


def test_hidden_temp_folders_and_strays_are_not_runs(tmp_path: Path) -> None:
    run = _new(tmp_path)
    (tmp_path / ".tmp-deadbeef").mkdir()
    (tmp_path / "2026-no-run-json").mkdir()
    (tmp_path / "README.md").write_text("runs live here")
    assert [r["id"] for r in list_runs(tmp_path)] == [run.id]
    with pytest.raises(RunNotFound):
        find_run(tmp_path, "2026-no")


# ----------------------------------------------------------------------------- status
def test_status_update_round_trip(tmp_path: Path) -> None:
    run = _new(tmp_path)
    run.update(tags={"note": "x"}, env_steps=1200)
    run.heartbeat()
    run.finish("interrupted")
    again = find_run(tmp_path, run.id)
    assert again.info["status"] == "interrupted" and again.status == "interrupted"
    assert again.info["tags"] == {"note": "x"} and again.info["env_steps"] == 1200
    assert again.info["ended"] is not None and again.info == run.info
    assert [p.name for p in run.dir.iterdir() if p.name.startswith(".")] == []  # no temp files left
    with pytest.raises(DctError):
        run.finish("running")
    with pytest.raises(DctError):
        run.finish("exploded")


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_dead_running_run_is_listed_as_stale_without_rewriting_it(tmp_path: Path) -> None:
    old = (dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)).isoformat()
    dead = _new(tmp_path)
    dead.update(pid=_dead_pid(), heartbeat=old)
    recent = _new(tmp_path, recipe="recent")
    recent.update(pid=_dead_pid())  # heartbeat fresh: maybe it only just exited
    alive = _new(tmp_path, recipe="alive")
    alive.update(heartbeat=old)  # old heartbeat but this very process owns it
    before = (dead.dir / "run.json").read_text()
    status = {r["recipe"]: r["status"] for r in list_runs(tmp_path)}
    assert status == {"quick": "stale", "recent": "running", "alive": "running"}
    assert (dead.dir / "run.json").read_text() == before
    assert [r["id"] for r in list_runs(tmp_path, status="stale")] == [dead.id]


def test_list_runs_newest_first_and_filters(tmp_path: Path) -> None:
    train = _new(tmp_path, recipe="alpha")
    evaluation = _new(tmp_path, recipe="alpha", kind="eval", parent=train.id)
    other = _new(tmp_path, recipe="beta")
    train.finish("done")
    for run, created in (
        (train, "2026-01-01T00:00:00.000Z"),
        (evaluation, "2026-01-02T00:00:00.000Z"),
        (other, "2026-01-03T00:00:00.000Z"),
    ):
        run.update(created=created)
    assert [r["id"] for r in list_runs(tmp_path)] == [other.id, evaluation.id, train.id]
    assert [r["id"] for r in list_runs(tmp_path, status="done")] == [train.id]
    assert [r["id"] for r in list_runs(tmp_path, kind="eval")] == [evaluation.id]
    assert [r["id"] for r in list_runs(tmp_path, recipe="alpha")] == [evaluation.id, train.id]
    assert list_runs(tmp_path, recipe="alpha", status="failed") == []
    assert list_runs(tmp_path / "not-yet") == []


def test_next_log_path_numbers_resumed_segments(tmp_path: Path) -> None:
    run = _new(tmp_path)
    assert run.next_log_path() == run.dir / "log.mcap"
    (run.dir / "log.mcap.partial").write_bytes(b"")  # crashed first segment
    assert run.next_log_path() == run.dir / "log-001.mcap"
    (run.dir / "log-001.mcap").write_bytes(b"")
    assert run.next_log_path() == run.dir / "log-002.mcap"
    assert [p.name for p in run.log_segments()] == ["log.mcap.partial", "log-001.mcap"]


def test_default_runs_dir(monkeypatch) -> None:
    monkeypatch.delenv("DCT_RUNS_DIR", raising=False)
    assert default_runs_dir() == Path("runs")
    monkeypatch.setenv("DCT_RUNS_DIR", "/data/experiments")
    assert default_runs_dir() == Path("/data/experiments")


# ----------------------------------------------------------------------------- the shared primitives
@pytest.mark.parametrize("pid", ["abc", -1, 0, True, None, 2**80, 1.5])
def test_a_pid_that_cannot_be_a_process_is_not_alive(pid) -> None:
    # -1 would ask the kernel about every process (os.kill(-1, 0) succeeds): it must not read as alive
    assert registry.pid_alive(pid, socket.gethostname()) is False


def test_pid_alive_knows_this_process_and_only_this_host() -> None:
    me = registry.this_process()
    assert registry.pid_alive(me["pid"], me["host"]) is True
    assert registry.pid_alive(me["pid"], me["host"] + "-elsewhere") is False


def test_one_bad_run_json_pid_does_not_break_the_listing(tmp_path: Path) -> None:
    good, bad = _new(tmp_path), _new(tmp_path, recipe="bad")
    bad.update(pid="abc", heartbeat="2020-01-01T00:00:00.000Z")
    rows = {r["recipe"]: r for r in list_runs(tmp_path)}
    assert {k: r["status"] for k, r in rows.items()} == {"quick": "running", "bad": "corrupt"}
    assert "'pid'" in rows["bad"]["error"] and find_run(tmp_path, good.id).status == "running"


def test_atomic_write_keeps_the_old_file_on_failure_and_replaces_a_symlink(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "state.json"
    registry.write_json_atomic(path, {"v": 1})

    def fail(src, dst):
        raise OSError("disk full")

    with monkeypatch.context() as m:
        m.setattr(os, "replace", fail)
        with pytest.raises(OSError):
            registry.write_json_atomic(path, {"v": 2})
    assert json.loads(path.read_text()) == {"v": 1} and [p.name for p in tmp_path.iterdir()] == ["state.json"]
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me")
    link = tmp_path / "link.json"
    link.symlink_to(outside)
    registry.write_json_atomic(link, {"v": 3})
    assert outside.read_text() == "keep me" and not link.is_symlink() and json.loads(link.read_text()) == {"v": 3}


def test_entry_folder_is_never_half_made(tmp_path: Path) -> None:
    def fill(folder: Path, entry_id: str) -> None:
        (folder / "a.txt").write_text(entry_id)
        raise OSError("interrupted while filling")

    with pytest.raises(OSError):
        registry.create_entry_dir(tmp_path, lambda: "x-1", fill, "thing")
    assert list(tmp_path.iterdir()) == []
    ids = iter(["x-1", "x-1", "x-2"])
    first = registry.create_entry_dir(tmp_path, lambda: next(ids), lambda f, i: (f / "id").write_text(i), "thing")
    second = registry.create_entry_dir(tmp_path, lambda: next(ids), lambda f, i: (f / "id").write_text(i), "thing")
    assert (first.name, second.name) == ("x-1", "x-2") and (first / "id").read_text() == "x-1"
    with pytest.raises(DctError, match="could not find a free thing id"):
        registry.create_entry_dir(tmp_path, lambda: "x-1", lambda f, i: (f / "id").write_text(i), "thing")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x-1", "x-2"]


def test_clock_round_trips_milliseconds_in_utc() -> None:
    t = dt.datetime(2026, 1, 2, 3, 4, 5, 678901, tzinfo=dt.UTC)
    assert registry.iso(t) == "2026-01-02T03:04:05.678Z"
    assert registry.parse_iso(registry.iso(t)) == t.replace(microsecond=678000)
    assert registry.now_iso().endswith("Z")


# --------------------------------------------------------------------------- the one run lifecycle
def _life_run(tmp_path: Path) -> registry.Run:
    return create_run(tmp_path, "quick", 0, "eval", "name: quick\n", "name: quick\n", locked=True)


def _on_disk(run: registry.Run) -> dict:
    return json.loads((run.dir / "run.json").read_text())


def test_lifecycle_finishes_with_the_status_the_body_set_after_its_cleanups(tmp_path: Path) -> None:
    from dct.registry.lifecycle import run_lifecycle

    run, order = _life_run(tmp_path), []
    with run_lifecycle(run) as life:
        life.on_exit(lambda: order.append(("first registered", _on_disk(run)["status"])))
        life.on_exit(lambda: order.append(("last registered", _on_disk(run)["status"])))
        life.status = "done"
    # cleanups ran last-registered first, while the run was still running; then it finished, unlocked
    assert order == [("last registered", "running"), ("first registered", "running")]
    info = _on_disk(run)
    assert info["status"] == "done" and info["ended"] and "error" not in info and run.locked is False


def test_lifecycle_records_a_failure_and_an_interrupt(tmp_path: Path) -> None:
    from dct.registry.lifecycle import run_lifecycle

    failed = _life_run(tmp_path)
    with pytest.raises(ValueError), run_lifecycle(failed) as life:
        life.on_exit(lambda: None)
        raise ValueError("disk on fire")
    assert _on_disk(failed)["status"] == "failed" and _on_disk(failed)["error"] == "disk on fire"

    stopped = _life_run(tmp_path)
    with pytest.raises(KeyboardInterrupt), run_lifecycle(stopped):
        raise KeyboardInterrupt
    assert _on_disk(stopped)["status"] == "interrupted" and "error" not in _on_disk(stopped)

    # a loop that turns signals into a flag: a KeyboardInterrupt that still arrives fails the run
    own = _life_run(tmp_path)
    with pytest.raises(KeyboardInterrupt), run_lifecycle(own, interrupt=False) as life:
        life.end_fields = lambda: {"env_steps": 40}
        raise KeyboardInterrupt
    assert _on_disk(own)["status"] == "failed" and _on_disk(own)["env_steps"] == 40 and _on_disk(own)["error"] is None


def test_lifecycle_leaves_a_done_run_to_its_caller_with_finish_done_off(tmp_path: Path) -> None:
    from dct.registry.lifecycle import run_lifecycle

    run = _life_run(tmp_path)
    with run_lifecycle(run, finish_done=False) as life:
        life.status = "done"
    assert _on_disk(run)["status"] == "running" and run.locked  # metrics.json comes first
    run.finish("done")
    assert _on_disk(run)["status"] == "done"


def test_lifecycle_heartbeat_is_throttled(tmp_path: Path, monkeypatch) -> None:
    import dct.registry.lifecycle as lifecycle

    run = _life_run(tmp_path)
    with lifecycle.run_lifecycle(run) as life:
        life.beat(env_steps=1)  # within HEARTBEAT_S of the start: nothing written
        assert "env_steps" not in _on_disk(run)
        monkeypatch.setattr(lifecycle, "HEARTBEAT_S", -1.0)
        life.beat(env_steps=2)
        assert _on_disk(run)["env_steps"] == 2
        life.status = "done"
