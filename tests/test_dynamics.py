"""Dynamics (eq. 1-4) and reward (eq. 15-16) on hand-computed cases."""

import numpy as np
import pytest

from dct.core.recipe import PlatoonConfig, RewardConfig
from dct.platoon.dynamics import (
    collided,
    desired_gap_m,
    gaps_m,
    lag_step_response,
    multi_hop_desired_m,
    multi_hop_spacing_error_m,
    step_vehicles,
    tracking_errors,
)
from dct.platoon.reward import jerk_term, reward

CFG = PlatoonConfig()


def test_lag_response_to_step_matches_closed_form():
    pos, v, a = np.zeros(1), np.zeros(1), np.zeros(1)
    accels = []
    for _ in range(30):
        pos, v, a = step_vehicles(pos, v + 10.0 * 0, a, np.array([1.5]), CFG)
        accels.append(a[0])
    t = np.arange(1, 31) * CFG.dt_s
    np.testing.assert_allclose(accels, lag_step_response(t, 1.5, CFG), rtol=1e-12)
    # the lag is first order: after one tau (5 steps) about 1 - (0.8)^5 = 67 % of the command
    assert accels[4] == pytest.approx(1.5 * (1 - 0.8**5))


def test_speed_integrates_old_accel_and_position_the_new_speed():
    p, v, a = step_vehicles(np.array([0.0]), np.array([10.0]), np.array([2.0]), np.array([0.0]), CFG)
    assert v[0] == pytest.approx(10.2)
    assert p[0] == pytest.approx(1.02)
    assert a[0] == pytest.approx(0.8 * 2.0)


def test_speeds_never_negative_and_commands_clipped():
    p, v, a = np.zeros(3), np.array([0.1, 0.0, 5.0]), np.array([-3.0, -3.0, 0.0])
    for _ in range(50):
        p, v, a = step_vehicles(p, v, a, np.array([-10.0, -10.0, 10.0]), CFG)
        assert np.all(v >= 0)
        assert np.all(a >= CFG.accel_min_mps2) and np.all(a <= CFG.accel_max_mps2)
    assert v[2] <= CFG.speed_max_mps


def _platoon_at_desired_gaps(speed=10.0, n=6):
    v = np.full(n, speed)
    gaps = desired_gap_m(v[1:], CFG)
    pos = np.concatenate([[0.0], -np.cumsum(gaps + CFG.length_m)])
    return pos, v


def test_spacing_error_stays_zero_while_leader_cruises():
    pos, v = _platoon_at_desired_gaps()
    a = np.zeros_like(v)
    for _ in range(600):
        pos, v, a = step_vehicles(pos, v, a, np.zeros_like(v), CFG)
        _, spacing, speed_err = tracking_errors(pos, v, CFG)
        assert np.nanmax(np.abs(spacing)) < 1e-9
        assert np.nanmax(np.abs(speed_err)) < 1e-12


def test_gaps_and_errors_by_hand():
    pos = np.array([100.0, 80.0, 55.0])
    v = np.array([10.0, 12.0, 11.0])
    gap, spacing, speed_err = tracking_errors(pos, v, CFG)
    assert np.isnan(gap[0]) and np.isnan(spacing[0]) and np.isnan(speed_err[0])
    assert gap[1] == pytest.approx(20.0 - 4.5)
    assert spacing[1] == pytest.approx(15.5 - (2.0 + 1.0 * 12.0))
    assert speed_err[2] == pytest.approx(12.0 - 11.0)


def test_multi_hop_error_is_zero_at_desired_gaps_and_measures_front_minus_back():
    pos, v = _platoon_at_desired_gaps(speed=8.0)
    for rear in range(1, 6):
        for front in range(rear):
            e_p = multi_hop_spacing_error_m(pos[front], pos[rear], rear - front, v[rear], CFG)
            assert abs(e_p) < 1e-9
    pos2 = pos.copy()
    pos2[0] += 3.0  # the leader 3 m further ahead: every pair with the leader in front is 3 m long
    for rear in range(1, 6):
        assert multi_hop_spacing_error_m(pos2[0], pos2[rear], rear, v[rear], CFG) == pytest.approx(3.0)


def test_multi_hop_desired_distance_uses_the_rear_vehicles_speed_for_every_hop():
    # 3 hops, rear at 10 m/s: 3 (d0 + l) + h * 3 * 10, whatever the vehicles in between drive
    assert multi_hop_desired_m(3, np.array(10.0), CFG) == pytest.approx(3 * (2.0 + 4.5) + 1.0 * 3 * 10.0)
    e_p = multi_hop_spacing_error_m(np.array(100.0), np.array(40.0), 2, np.array(5.0), CFG)
    assert e_p == pytest.approx(60.0 - (2 * 6.5 + 2 * 5.0))
    # one hop: the eq. 2 gap plus one vehicle length
    v = np.array([0.0, 7.0, 13.0])
    np.testing.assert_allclose(multi_hop_desired_m(1, v, CFG), desired_gap_m(v, CFG) + CFG.length_m)


def test_collision_is_gap_at_or_below_zero():
    pos = np.array([[10.0, 5.5, 0.0], [10.0, 5.4, 0.0]])
    gap = gaps_m(pos, CFG)
    assert collided(gap).tolist() == [True, False]


def test_reward_terms_by_hand():
    w = RewardConfig(w_gap=1.0, w_speed=2.0, w_jerk=0.5, w_safe=10.0)
    zero = np.zeros(1)
    assert reward(np.array([2.0]), zero, zero, zero, np.array([50.0]), CFG, w)[0] == pytest.approx(-4.0)
    assert reward(zero, np.array([-1.5]), zero, zero, np.array([50.0]), CFG, w)[0] == pytest.approx(-4.5)
    # jerk: accel 0 -> 0.6 in 0.1 s = 6 m/s^3, normalised by (3 - -3)/0.1 = 60 -> (0.1)^2 = 0.01
    assert jerk_term(zero, np.array([0.6]), CFG)[0] == pytest.approx(0.01)
    assert reward(zero, zero, zero, np.array([0.6]), np.array([50.0]), CFG, w)[0] == pytest.approx(-0.005)
    # safety: gap 0.5 m < d_safe 2 m -> 10 * 1.5
    assert reward(zero, zero, zero, zero, np.array([0.5]), CFG, w)[0] == pytest.approx(-15.0)
    assert reward(zero, zero, zero, zero, np.array([2.5]), CFG, w)[0] == 0.0
