"""Torch threads from the free cores: a learner never takes a core another process is using."""

from __future__ import annotations

import pytest

from dct.agents import threads


@pytest.mark.parametrize(
    ("cores", "load", "jobs", "expected"),
    [(2, 0.0, 1, 2), (2, 0.9, 1, 1), (2, 0.1, 1, 2), (2, 7.0, 1, 1), (2, 0.0, 2, 1), (8, 2.0, 2, 4), (8, 6.0, 2, 2)],
)
def test_auto_threads_takes_its_share_of_the_cores_that_are_free(monkeypatch, cores, load, jobs, expected):
    monkeypatch.setattr(threads.os, "sched_getaffinity", lambda pid: set(range(cores)), raising=False)
    monkeypatch.setattr(threads.os, "getloadavg", lambda: (load, load, load))
    assert threads.auto_threads(jobs) == expected


def test_set_torch_threads_sets_and_returns_the_count():
    import torch

    before = torch.get_num_threads()
    try:
        n = 2 if before == 1 else 1  # differs from the current count: a setter that does nothing fails
        assert threads.set_torch_threads(n) == n and torch.get_num_threads() == n
    finally:
        torch.set_num_threads(before)
