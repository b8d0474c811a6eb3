"""Shared fixtures (helpers live in tests/helpers.py)."""

from __future__ import annotations

import pytest

from tests.helpers import constant_leader, make_recipe  # noqa: F401  (re-exported for older imports)


@pytest.fixture
def runs_dir(tmp_path, monkeypatch):
    d = tmp_path / "runs"
    monkeypatch.setenv("DCT_RUNS_DIR", str(d))
    return d
