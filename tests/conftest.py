"""Shared fixtures (helpers live in tests/helpers.py)."""

from __future__ import annotations

import pytest

from tests.helpers import constant_leader, make_recipe  # noqa: F401  (re-exported for older imports)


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
