"""Shared fixtures (helpers live in tests/helpers.py)."""

from __future__ import annotations

import pytest

from tests.helpers import CACC, SMALL, constant_leader, make_recipe, run_cli  # noqa: F401  (re-exported for older imports)


@pytest.fixture(autouse=True)
def no_yardstick_rows(monkeypatch):
    """`dct eval` adds two yardstick evaluations to every table it prints: the suite's many evals are about
    other things, so they skip them (DCT_YARDSTICK=0); tests/test_eval_tables.py turns them back on."""
    monkeypatch.setenv("DCT_YARDSTICK", "0")


@pytest.fixture
def runs_dir(tmp_path, monkeypatch):
    d = tmp_path / "runs"
    monkeypatch.setenv("DCT_RUNS_DIR", str(d))
    return d


@pytest.fixture
def one_torch_thread():
    """Small nets: intra-op threads only add contention (orders of magnitude on a loaded 2-core box)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def eval_run(tmp_path_factory):
    """One real classical eval run folder (2 episodes of 100 steps); tests copy it before damaging it."""
    import dct.loops.evaluate

    runs = tmp_path_factory.mktemp("runs")
    options = dct.loops.evaluate.recorder_options
    with pytest.MonkeyPatch.context() as mp:
        # small chunks (a long run's log has many): a cut then leaves whole episodes and a fragment
        mp.setattr(dct.loops.evaluate, "recorder_options", lambda r, i: {**options(r, i), "chunk_size": 1 << 14})
        run_cli("eval", CACC, *SMALL, "-q", "--runs-dir", runs)
    (run_dir,) = [p for p in runs.iterdir() if p.is_dir()]
    return run_dir
