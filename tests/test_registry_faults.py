"""Issue 37, item 4: the registry under faults and at scale. Damaged run folders are listed as damaged
with why (and skipped by `report` with a warning), a full disk mid-write leaves the previous state and a
failed run, an unwritable runs dir is one clear line, concurrent evaluations get unique complete ids, and
listing grows at most linearly with the registry."""

from __future__ import annotations

import errno
import json
import os
import shutil
import sys
import time
from pathlib import Path

import pytest

from dct.registry import list_runs, read_info
from tests.helpers import CACC, refused, registry_is_whole, run_cli

TINY = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.splits=[]", "--set", "eval.seeds=[0]",
        "--set", "leader.window_steps=20", "-q"]  # fmt: skip


def _eval(runs_dir: Path) -> Path:
    before = set(runs_dir.iterdir()) if runs_dir.is_dir() else set()
    assert run_cli("eval", CACC, *TINY, "--runs-dir", runs_dir).exit_code == 0
    (new,) = set(runs_dir.iterdir()) - before
    return new


def _clone(run_dir: Path, suffix: str) -> Path:
    info = json.loads((run_dir / "run.json").read_text())
    new_id = f"{info['id']}{suffix}"
    new = Path(shutil.copytree(run_dir, run_dir.parent / new_id))
    (new / "run.json").write_text(json.dumps({**info, "id": new_id}))
    return new


def test_damaged_run_folders_are_listed_as_damaged_with_why(tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    whole = _eval(runs_dir)
    truncated = _clone(whole, "-trunc")
    (truncated / "metrics.json").write_bytes((truncated / "metrics.json").read_bytes()[:200])
    mistyped = _clone(whole, "-types")
    metrics = json.loads((mistyped / "metrics.json").read_text())
    (mistyped / "metrics.json").write_text(json.dumps({**metrics, "episodes": "many"}))
    no_log = _clone(whole, "-nolog")
    (no_log / "log.mcap").unlink()
    partial = _clone(whole, "-partial")
    (partial / "log.mcap").rename(partial / "log.mcap.partial")
    corrupt = _clone(whole, "-corrupt")
    (corrupt / "run.json").write_text('{"id": ')

    rows = {r["id"]: r for r in json.loads(run_cli("runs", "--json", "--runs-dir", runs_dir).stdout)}
    assert rows[whole.name]["status"] == "done" and "error" not in rows[whole.name]
    expected = {truncated: ("damaged", "metrics.json is not JSON"),
                mistyped: ("damaged", "metrics.json field 'episodes' has a wrong type (str)"),
                no_log: ("damaged", "its log is missing"),
                partial: ("damaged", "its log never finished (only log.mcap.partial)"),
                corrupt: ("corrupt", "run.json is not JSON")}  # fmt: skip
    for run_dir, (status, why) in expected.items():
        assert rows[run_dir.name]["status"] == status, rows[run_dir.name]
        assert why in rows[run_dir.name]["error"], rows[run_dir.name]
    res = run_cli("runs", "--runs-dir", runs_dir)
    assert "4 run(s) damaged" in " ".join(res.stderr.split()) and "1 run(s) corrupt" in res.stderr, res.stderr
    only = json.loads(run_cli("runs", "--json", "--status", "damaged", "--runs-dir", runs_dir).stdout)
    assert {r["id"] for r in only} == {truncated.name, mistyped.name, no_log.name, partial.name}


def test_runs_filter_by_method_reads_run_json_and_older_runs_resolved_recipe(tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    cacc = _eval(runs_dir)
    assert read_info(cacc)["method"] == "path-cacc"
    assert run_cli("eval", CACC, *TINY, "--set", "algo=dwoc", "--runs-dir", runs_dir).exit_code == 0
    old = _clone(cacc, "-old")  # written before run.json kept the method
    info = json.loads((old / "run.json").read_text())
    del info["method"]
    (old / "run.json").write_text(json.dumps(info))
    assert {r["id"] for r in list_runs(runs_dir, method="path-cacc")} == {cacc.name, old.name}
    (dwoc,) = json.loads(run_cli("runs", "--json", "--method", "dwoc", "--runs-dir", runs_dir).stdout)
    assert dwoc["method"] == "dwoc"
    refused("runs", "--method", "no-such", "--runs-dir", runs_dir, match="no-such")


def test_a_full_disk_while_writing_metrics_leaves_the_previous_state_and_a_failed_run(tmp_path, monkeypatch) -> None:
    import dct.registry.atomic as atomic

    runs_dir = tmp_path / "runs"
    real_fdopen = atomic.os.fdopen

    class FullDisk:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    def fdopen(fd, mode="r", *args, **kwargs):
        fh = real_fdopen(fd, mode, *args, **kwargs)
        return FullDisk(fh) if "metrics.json" in os.readlink(f"/proc/self/fd/{fd}") else fh

    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc/self/fd to tell which file is written")
    monkeypatch.setattr(atomic.os, "fdopen", fdopen)
    refused("eval", CACC, *TINY, "--runs-dir", runs_dir, match="No space left on device")
    (run_dir,) = runs_dir.iterdir()
    info = read_info(run_dir)
    assert info is not None and info["status"] == "failed"  # run.json is whole: the previous state plus the end
    assert not (run_dir / "metrics.json").exists()
    assert not [p for p in run_dir.iterdir() if p.name.endswith(".tmp")]
    (row,) = list_runs(runs_dir)
    assert row["status"] == "failed"
    registry_is_whole(runs_dir)


def test_an_atomic_write_that_fails_keeps_the_old_file(tmp_path, monkeypatch) -> None:
    import dct.registry.atomic as atomic

    target = tmp_path / "run.json"
    atomic.write_json_atomic(target, {"status": "running"})

    def no_space(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", no_space)
    with pytest.raises(OSError, match="No space left"):
        atomic.write_json_atomic(target, {"status": "done"})
    assert json.loads(target.read_text()) == {"status": "running"}
    assert [p.name for p in tmp_path.iterdir()] == ["run.json"]


@pytest.mark.skipif(sys.platform == "win32" or os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_runs_dir_is_a_clear_error(tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    runs_dir.mkdir()
    runs_dir.chmod(0o555)
    try:
        refused("eval", CACC, *TINY, "--runs-dir", runs_dir, match=f"the registry {runs_dir} cannot hold runs")
    finally:
        runs_dir.chmod(0o755)
    assert not any(runs_dir.iterdir())


def test_a_runs_dir_on_a_read_only_mount_is_a_clear_error(tmp_path, monkeypatch) -> None:
    """What a read-only file system says (EROFS), also for root, where permission bits do not hold."""
    import dct.registry.ids as ids

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(ids.Path, "mkdir", read_only)
    refused("eval", CACC, *TINY, "--runs-dir", tmp_path / "runs",
            match=f"the registry {tmp_path / 'runs'} cannot hold runs: Read-only file system")  # fmt: skip


def test_a_registry_made_by_a_concurrent_evaluation_mid_check_is_accepted(tmp_path, monkeypatch) -> None:
    """The race CI once met with eight evaluations: another process creates the registry while this one
    asks whether it exists; that is a folder, never 'not a folder'."""
    import dct.registry.ids as ids

    root = tmp_path / "runs"
    real_exists = ids.Path.exists

    def exists_while_another_process_creates_it(self, *args, **kwargs):
        if self == root:
            root.mkdir(exist_ok=True)
        return real_exists(self, *args, **kwargs)

    monkeypatch.setattr(ids.Path, "exists", exists_while_another_process_creates_it)
    assert ids.ensure_root(root) == root and root.is_dir()


def _eval_in_child(runs_dir: str) -> int:
    from typer.testing import CliRunner

    from dct.cli.main import app

    return CliRunner().invoke(app, ["eval", CACC, *TINY, "--runs-dir", runs_dir]).exit_code


@pytest.mark.slow  # eight processes
def test_eight_concurrent_evaluations_get_eight_unique_complete_ids(tmp_path) -> None:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    runs_dir = tmp_path / "runs"
    with ProcessPoolExecutor(8, mp_context=mp.get_context("fork")) as pool:
        codes = list(pool.map(_eval_in_child, [str(runs_dir)] * 8))
    assert codes == [0] * 8
    rows = list_runs(runs_dir)
    assert len(rows) == 8 and len({r["id"] for r in rows}) == 8
    assert all(r["status"] == "done" and "error" not in r for r in rows), rows
    registry_is_whole(runs_dir)


def _fabricate(template: Path, runs_dir: Path, n: int) -> None:
    info = json.loads((template / "run.json").read_text())
    runs_dir.mkdir(parents=True)
    for i in range(n):
        run_id = f"20260101-000000-bench-s0-{i:06x}"
        folder = runs_dir / run_id
        folder.mkdir()
        for name in ("recipe.yaml", "resolved.yaml", "metrics.json", "log.mcap"):
            os.link(template / name, folder / name)
        (folder / "run.json").write_text(json.dumps({**info, "id": run_id, "method": "dwoc" if i % 10 else "acc"}))


def _best_of(fn, repeat: int = 3) -> float:
    """The least CPU time of this process over `repeat` calls: wall time would count whatever else the
    machine runs meanwhile (another xdist worker), which slows one listing and not the other."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


@pytest.mark.slow  # builds 2,000 run folders
def test_listing_grows_at_most_linearly_with_the_registry(tmp_path) -> None:
    """2,000 runs against 20: the listing (and the method filter) takes at most ~1.5x the linear share
    (a per-run cost, no quadratic work). The absolute figure is benchmarks/bench_registry.py's."""
    template = _eval(tmp_path / "t")
    _fabricate(template, tmp_path / "small", 20)
    _fabricate(template, tmp_path / "large", 2000)
    assert len(list_runs(tmp_path / "large")) == 2000
    assert len(list_runs(tmp_path / "large", method="acc")) == 200
    for kwargs in ({}, {"method": "acc"}):
        small = _best_of(lambda: list_runs(tmp_path / "small", **kwargs))  # noqa: B023
        large = _best_of(lambda: list_runs(tmp_path / "large", **kwargs))  # noqa: B023
        assert large <= 1.5 * 100 * small + 0.05, (kwargs, small, large)


def test_a_done_run_whose_only_log_is_partial_is_analysed_with_a_warning(tmp_path) -> None:
    runs_dir = tmp_path / "runs"
    run_dir = _eval(runs_dir)
    (run_dir / "log.mcap").rename(run_dir / "log.mcap.partial")
    for command, out in (("compare", tmp_path / "compare"), ("heatmap", tmp_path / "heatmap.png")):
        res = run_cli(command, run_dir.name, "--out", out, "--runs-dir", runs_dir)
        assert res.exit_code == 0, res.output
        assert res.stderr.count("warning:") == 1 and "log.mcap.partial damaged or unfinished" in res.stderr, res.stderr
