"""Mailbox: newest sample per sender and receiver, ages, delayed arrival, staleness."""

from __future__ import annotations

import numpy as np
import pytest

from dct.channel.base import Transmission
from dct.channel.mailbox import Mailbox

E, N, F = 2, 3, 2
DT_S = 0.1


def tx(delivered: np.ndarray | bool = True, delay_ms: np.ndarray | float = 0.0) -> Transmission:
    d = np.broadcast_to(np.asarray(delivered, dtype=bool), (E, N, N)).copy()
    d[:, np.arange(N), np.arange(N)] = True
    delay = np.where(d, np.broadcast_to(np.asarray(delay_ms, dtype=float), (E, N, N)), np.nan)
    return Transmission(delivered=d, delay_ms=delay)


def samples_at(step: int) -> np.ndarray:
    """Sample features that name the step and the sender, so a read shows which one is held."""
    out = np.empty((E, N, F))
    out[..., 0] = step
    out[..., 1] = np.arange(N)
    return out


def box(max_age_ms: float = 500.0) -> Mailbox:
    return Mailbox(E, N, F, DT_S, max_age_ms)


def test_ideal_delivery_is_usable_at_once_with_age_zero():
    b = box()
    b.post(0, samples_at(0), tx())
    samples, age, avail = b.read(0)
    assert avail.all()
    np.testing.assert_array_equal(age, 0.0)
    assert samples.shape == (E, N, N, F)
    np.testing.assert_array_equal(samples[..., 0], 0)
    # [sender][receiver]: feature 1 names the sender.
    np.testing.assert_array_equal(samples[0, :, :, 1], np.repeat(np.arange(N)[:, None], N, axis=1))


def test_ages_grow_by_dt_without_delivery_and_reset_on_delivery():
    b = box(max_age_ms=10_000)
    b.post(0, samples_at(0), tx())
    b.read(0)
    for k in range(1, 6):
        b.post(k, samples_at(k), tx(delivered=False))
        _, age, avail = b.read(k)
        off = ~np.eye(N, dtype=bool)
        np.testing.assert_allclose(age[:, off], 100.0 * k)
        assert avail[:, off].all()
        np.testing.assert_array_equal(np.diagonal(age, axis1=1, axis2=2), 0.0)
    b.post(6, samples_at(6), tx())
    samples, age, _ = b.read(6)
    np.testing.assert_array_equal(age, 0.0)
    np.testing.assert_array_equal(samples[..., 0], 6)


@pytest.mark.parametrize(("delay_ms", "lag"), [(0.0, 0), (30.0, 1), (100.0, 1), (100.5, 2), (250.0, 3)])
def test_delayed_packet_is_usable_from_step_plus_ceil_delay_over_dt(delay_ms, lag):
    b = box()
    b.post(10, samples_at(10), tx(delay_ms=delay_ms))
    _, _, avail = b.read(10)
    off = ~np.eye(N, dtype=bool)
    for k in range(11, 10 + lag + 1):
        assert avail[:, off].any() == (lag == 0)
        b.post(k, samples_at(k), tx(delivered=False))
        _, age, avail = b.read(k)
    samples, age, avail = b.read(10 + lag)
    assert avail[:, off].all()
    np.testing.assert_allclose(age[:, off], 100.0 * lag)
    np.testing.assert_array_equal(samples[:, off][..., 0], 10)
    if lag:
        # One step earlier it was not there yet.
        b2 = box()
        b2.post(10, samples_at(10), tx(delay_ms=delay_ms))
        for k in range(11, 10 + lag):
            b2.post(k, samples_at(k), tx(delivered=False))
        _, _, early = b2.read(10 + lag - 1)
        assert not early[:, off].any()


def test_stale_sample_becomes_unavailable_beyond_max_age():
    b = box(max_age_ms=300.0)
    b.post(0, samples_at(0), tx())
    off = ~np.eye(N, dtype=bool)
    for k in range(1, 6):
        b.post(k, samples_at(k), tx(delivered=False))
        _, age, avail = b.read(k)
        assert avail[:, off].all() == (k * 100.0 <= 300.0)
        np.testing.assert_allclose(age[:, off], 100.0 * k)  # the age is still reported


def test_packet_that_would_arrive_too_old_is_dropped():
    b = box(max_age_ms=300.0)
    b.post(0, samples_at(0), tx(delay_ms=350.0))
    off = ~np.eye(N, dtype=bool)
    assert b.last_drop[:, off].all() and not b.last_drop[:, np.arange(N), np.arange(N)].any()
    for k in range(1, 8):
        b.post(k, samples_at(k), tx(delivered=False))
        _, age, _ = b.read(k)
        assert np.isnan(age[:, off]).all()


def test_older_sample_arriving_later_does_not_replace_a_newer_one():
    b = box()
    b.post(0, samples_at(0), tx(delay_ms=250.0))  # arrives at step 3
    b.read(0)
    b.post(1, samples_at(1), tx(delay_ms=50.0))  # arrives at step 2
    b.read(1)
    for k in (2, 3, 4):
        b.post(k, samples_at(k), tx(delivered=False))
        samples, age, _ = b.read(k)
        off = ~np.eye(N, dtype=bool)
        np.testing.assert_array_equal(samples[:, off][..., 0], 1)
        np.testing.assert_allclose(age[:, off], 100.0 * (k - 1))


def test_last_drop_marks_lost_packets_only_off_the_diagonal():
    b = box()
    lost = np.zeros((E, N, N), dtype=bool)
    lost[0, 0, 1] = lost[1, 2, 0] = True
    b.post(0, samples_at(0), tx(delivered=~lost))
    np.testing.assert_array_equal(b.last_drop, lost)
    _, age, avail = b.read(0)
    assert not avail[0, 0, 1] and np.isnan(age[0, 0, 1])
    assert avail[0, 1, 0]


def test_reset_clears_only_the_masked_envs():
    b = box()
    b.post(0, samples_at(0), tx(delay_ms=150.0))  # in flight for both envs
    b.reset(np.array([True, False]))
    b.post(1, samples_at(1), tx(delivered=False))
    b.post(2, samples_at(2), tx(delivered=False))
    _, age, avail = b.read(2)
    off = ~np.eye(N, dtype=bool)
    assert np.isnan(age[0][off]).all() and not avail[0][off].any()
    np.testing.assert_allclose(age[1][off], 200.0)


def test_skipped_reads_still_deliver_and_per_env_steps_work():
    b = box()
    b.post(np.array([5, 50]), samples_at(0), tx(delay_ms=150.0))  # lag 2 in both envs
    # No read in between; a later post sweeps what became due.
    b.post(np.array([9, 54]), samples_at(1), tx(delivered=False))
    _, age, avail = b.read(np.array([9, 54]))
    off = ~np.eye(N, dtype=bool)
    assert avail[:, off].all()
    np.testing.assert_allclose(age[:, off], 400.0)


def test_own_sample_is_always_held_with_age_zero():
    b = box()
    b.post(3, samples_at(3), tx(delivered=False))
    samples, age, avail = b.read(3)
    d = np.arange(N)
    assert avail[:, d, d].all()
    np.testing.assert_array_equal(age[:, d, d], 0.0)
    np.testing.assert_array_equal(samples[:, d, d, 0], 3)
