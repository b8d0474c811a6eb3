"""C-V2X mode-4 model: radio formulas, shadowing and fading statistics, SPS, collisions, half-duplex."""

from __future__ import annotations

import numpy as np
import pytest

from dct.channel.base import Background
from dct.channel.cv2x import Cv2xChannel, NumpyBackground, lane_offsets_m
from dct.channel.cv2x_radio import (
    geometry_sinr_db,
    noise_floor_dbm,
    path_loss_db,
    per_from_sinr,
    rayleigh_power_gain,
    rx_power_mw,
    shadowing_step,
)
from dct.channel.cv2x_sps import Sps, choose_by_sensing, draw_counters
from dct.core.errors import RecipeError
from dct.core.recipe import BackgroundConfig, Cv2xConfig

Z = 4.5  # z of the statistical checks


# --------------------------------------------------------------------------- radio formulas
@pytest.mark.parametrize("d_m", [1.0, 10.0, 100.0])
def test_path_loss_matches_closed_form(d_m):
    expected = 47.86 + 10 * 2.15 * np.log10(d_m / 1.0)
    assert path_loss_db(d_m) == pytest.approx(expected, abs=1e-12)
    assert {1.0: 47.86, 10.0: 69.36, 100.0: 90.86}[d_m] == pytest.approx(expected)


def test_path_loss_clips_distance_below_one_metre():
    assert path_loss_db(0.0) == pytest.approx(47.86)
    assert path_loss_db(0.3) == pytest.approx(47.86)


def test_received_power_follows_the_db_chain():
    d = np.array([1.0, 13.5, 250.0])
    shadow = np.array([2.0, -1.5, 0.0])
    dbm = 23.0 + 3.0 + 3.0 - path_loss_db(d) - shadow
    np.testing.assert_allclose(rx_power_mw(d, shadow, 0.5), 0.5 * 10 ** (dbm / 10), rtol=1e-12)


def test_noise_floor_over_ten_resource_blocks():
    expected = -174 + 10 * np.log10(10 * 180e3) + 9
    assert noise_floor_dbm(10, 9.0) == pytest.approx(expected)
    assert noise_floor_dbm(10, 9.0) == pytest.approx(-102.45, abs=0.01)


@pytest.mark.parametrize(
    ("sinr_db", "per"),
    [(0, 1.0), (2, 0.9), (4, 0.7), (6, 0.4), (8, 0.13), (10, 0.045), (12, 0.017), (14, 0.007), (16, 0.0),
     (1, 0.95), (5, 0.55), (7, 0.265), (11, 0.031), (15, 0.0035), (-3, 1.0), (25, 0.0)],
)
def test_per_interpolates_the_190_byte_table(sinr_db, per):
    assert per_from_sinr(sinr_db) == pytest.approx(per)


# --------------------------------------------------------------------------- shadowing and fading
@pytest.mark.parametrize("lag_m", [5.0, 25.0, 50.0])
def test_shadowing_autocorrelation_is_exp_of_lag_over_25m(lag_m):
    rng = np.random.default_rng(0)
    chains, step_m, sigma = 20_000, 5.0, 3.0
    x0 = sigma * rng.standard_normal(chains)
    x = x0
    for _ in range(int(lag_m / step_m)):
        x = shadowing_step(x, np.full(chains, step_m), sigma, 25.0, rng.standard_normal(chains))
    rho = np.exp(-lag_m / 25.0)
    r = np.corrcoef(x0, x)[0, 1]
    assert abs(r - rho) <= Z * (1 - rho**2) / np.sqrt(chains)  # std of a sample correlation
    assert abs(x.std() - sigma) <= Z * sigma / np.sqrt(2 * chains)  # stays stationary


def test_platoon_shadowing_in_the_channel_is_symmetric_and_correlated_in_distance():
    n_envs, speed_mps, dt_s, steps = 3000, 7.0, 0.1, 10
    ch = Cv2xChannel(Cv2xConfig(), dt_s)
    ch.reset(n_envs, 2, np.random.default_rng(1))
    pos = np.array([14.0, 0.0])
    ch.transmit(0, np.tile(pos, (n_envs, 1)))
    x0 = ch.shadow_pp_db.copy()
    np.testing.assert_array_equal(x0, x0.transpose(0, 2, 1))
    for t in range(1, steps + 1):
        ch.transmit(t, np.tile(pos + speed_mps * dt_s * t, (n_envs, 1)))
    x1 = ch.shadow_pp_db
    np.testing.assert_array_equal(x1, x1.transpose(0, 2, 1))
    rho = np.exp(-speed_mps * dt_s * steps / 25.0)
    r = np.corrcoef(x0[:, 0, 1], x1[:, 0, 1])[0, 1]
    assert abs(r - rho) <= Z * (1 - rho**2) / np.sqrt(n_envs)
    assert abs(x0[:, 0, 1].std() - 3.0) <= Z * 3.0 / np.sqrt(2 * n_envs)


def test_rayleigh_power_gain_has_mean_one_and_exponential_law():
    h = rayleigh_power_gain(200_000, np.random.default_rng(0))
    assert abs(h.mean() - 1.0) <= Z / np.sqrt(h.size)  # Exp(1): std 1
    p = np.exp(-1.0)
    assert abs((h > 1.0).mean() - p) <= Z * np.sqrt(p * (1 - p) / h.size)


# --------------------------------------------------------------------------- SINR and collisions
def test_equal_distance_co_channel_transmitter_gives_zero_db():
    # Sender 0 at +20 m, receiver 1 at 0, interferer 2 at -20 m on the same resource.
    x = np.array([[20.0, 0.0, -20.0]])
    y = np.zeros_like(x)
    active = np.ones_like(x, dtype=bool)
    noise_mw = 10 ** (noise_floor_dbm() / 10)
    same = geometry_sinr_db(x, y, np.array([[40, 200, 40]]), active, 3, noise_mw)
    assert same[0, 0, 1] == pytest.approx(0.0, abs=1e-3)
    apart = geometry_sinr_db(x, y, np.array([[40, 200, 41]]), active, 3, noise_mw)
    snr = 29.0 - path_loss_db(20.0) - noise_floor_dbm()
    assert apart[0, 0, 1] == pytest.approx(snr, abs=1e-6)
    idle = geometry_sinr_db(x, y, np.array([[40, 200, 40]]), np.array([[True, True, False]]), 3, noise_mw)
    assert idle[0, 0, 1] == pytest.approx(snr, abs=1e-6)  # an inactive slot does not interfere


def forced_channel(resources: list[int], positions: list[float], n_envs: int = 40, **cfg) -> Cv2xChannel:
    """A static scene with the given reservations held for the whole test (no reselection)."""
    config = Cv2xConfig(shadowing_std_db=0.0, reselection_min=10_000, reselection_max=10_000, **cfg)
    ch = Cv2xChannel(config, 0.1)
    ch.reset(n_envs, len(positions), np.random.default_rng(7))
    ch.transmit(0, np.tile(positions, (n_envs, 1)))
    ch.sps.resource[:, : len(resources)] = resources
    return ch


def collect(ch: Cv2xChannel, positions: list[float], steps: int, n_envs: int = 40):
    pos = np.tile(positions, (n_envs, 1))
    out = [ch.transmit(t, pos) for t in range(1, steps + 1)]
    return np.stack([o.delivered for o in out]), np.stack([o.sinr_db for o in out])


def test_two_equal_distance_transmitters_on_one_resource_mostly_collide():
    pos = [20.0, 0.0, -20.0]
    ch = forced_channel([40, 200, 40], pos)  # 0 and 2 on subframe 10 subchannel 0; 1 on subframe 50
    delivered, sinr = collect(ch, pos, 50)
    assert abs(np.median(sinr[:, :, 0, 1])) < 0.5  # ratio of two Exp(1): median 0 dB
    assert abs(np.median(sinr[:, :, 2, 1])) < 0.5
    # Expected loss: E[PER(10 log10(h1 / h2))] with h1, h2 ~ Exp(1), about 0.76.
    rng = np.random.default_rng(0)
    expected = per_from_sinr(10 * np.log10(rng.exponential(size=10**6) / rng.exponential(size=10**6))).mean()
    assert expected > 0.7
    for s in (0, 2):
        lost = (~delivered[:, :, s, 1]).mean()
        assert abs(lost - expected) <= Z * np.sqrt(expected * (1 - expected) / delivered[:, :, s, 1].size)


def test_two_transmitters_on_different_subchannels_are_both_received():
    pos = [20.0, 0.0, -20.0]
    ch = forced_channel([40, 200, 41], pos)  # same subframe 10, subchannels 0 and 1
    delivered, sinr = collect(ch, pos, 50)
    assert delivered[:, :, 0, 1].mean() > 0.99 and delivered[:, :, 2, 1].mean() > 0.99
    assert np.median(sinr[:, :, 0, 1]) > 40


def test_half_duplex_receiver_transmitting_in_the_subframe_hears_nothing():
    pos = [20.0, 0.0, -20.0]
    ch = forced_channel([40, 42, 200], pos)  # 1 transmits in subframe 10 like 0, other subchannel
    delivered, sinr = collect(ch, pos, 50)
    assert not delivered[:, :, 0, 1].any() and not delivered[:, :, 1, 0].any()
    assert np.median(sinr[:, :, 0, 1]) > 40  # not for lack of signal
    assert delivered[:, :, 2, 1].mean() > 0.99  # other subframes are heard


def test_half_duplex_holds_in_a_crowded_random_scene():
    # 5 subframes x 4 subchannels: platoon members often share a subframe.
    cfg = Cv2xConfig(interval_ms=5.0)
    ch = Cv2xChannel(cfg, 0.1, BackgroundConfig(per_km=20.0))
    n_envs = 4
    ch.reset(n_envs, 6, np.random.default_rng(2))
    blocked_seen = 0
    for t in range(200):
        pos = np.tile(0.7 * t - 13.5 * np.arange(6), (n_envs, 1))
        if t == 0:
            ch.transmit(t, pos)
            continue
        sf = ch.sps.subframe[:, :6].copy()
        out = ch.transmit(t, pos)
        blocked = (sf[:, :, None] == sf[:, None, :]) & ~np.eye(6, dtype=bool)
        assert not out.delivered[blocked].any()
        blocked_seen += int(blocked.sum())
        # Delay = end of the reserved subframe + processing, for every delivered packet.
        sent = np.broadcast_to((sf + 1 + cfg.processing_ms)[:, :, None], out.delivered.shape)
        off = out.delivered & ~np.eye(6, dtype=bool)
        np.testing.assert_array_equal(out.delay_ms[off], sent[off])
    assert blocked_seen > 100


def test_invalid_background_slots_do_not_interfere():
    pos = np.tile([20.0, 0.0], (30, 1))
    ch = Cv2xChannel(Cv2xConfig(shadowing_std_db=0.0, reselection_min=10_000, reselection_max=10_000), 0.1)
    ch.reset(30, 2, np.random.default_rng(0))
    bg_on = Background(x_m=np.full((30, 1), -20.0), y_m=np.zeros((30, 1)), valid=np.ones((30, 1), bool))
    ch.transmit(0, pos, bg_on)
    ch.sps.resource[:, [0, 1, 2]] = [40, 200, 40]  # the background vehicle takes the sender's resource
    lost_on = np.mean([~ch.transmit(t, pos, bg_on).delivered[:, 0, 1] for t in range(1, 30)])
    assert lost_on > 0.65  # about 0.76 for equal powers
    bg_off = Background(x_m=bg_on.x_m, y_m=bg_on.y_m, valid=np.zeros((30, 1), bool))
    got_off = np.mean([ch.transmit(t, pos, bg_off).delivered[:, 0, 1] for t in range(30, 60)])
    assert got_off > 0.99


# --------------------------------------------------------------------------- delays and determinism
def run_cv2x(seed: int, steps: int = 100, n_envs: int = 3, **cfg):
    ch = Cv2xChannel(Cv2xConfig(**cfg), 0.1, BackgroundConfig(per_km=40.0))
    ch.reset(n_envs, 6, np.random.default_rng(seed))
    out = []
    for t in range(steps):
        out.append(ch.transmit(t, np.tile(0.7 * t - 13.5 * np.arange(6), (n_envs, 1))))
    return (np.stack([o.delivered for o in out]), np.stack([o.delay_ms for o in out]),
            np.stack([o.sinr_db for o in out]))


def test_delays_lie_within_one_interval_plus_processing():
    delivered, delay, _ = run_cv2x(0, processing_ms=2.0)
    off = delivered & ~np.eye(6, dtype=bool)
    d = delay[off]
    assert d.min() >= 1.0 + 2.0 and d.max() <= 100.0 + 2.0
    assert np.isnan(delay[~delivered]).all()
    np.testing.assert_array_equal(delay[:, :, np.arange(6), np.arange(6)], 0.0)
    # The delay is a whole number of subframes: reserved subframe index + 1.
    np.testing.assert_allclose((d - 2.0) % 1.0, 0.0)


def test_same_seed_same_output_different_seed_differs():
    a, b, c = run_cv2x(11), run_cv2x(11), run_cv2x(12)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[1], c[1], equal_nan=True)
    assert not np.allclose(a[2], c[2], equal_nan=True)


# --------------------------------------------------------------------------- semi-persistent scheduling
def test_reselection_counters_are_uniform_on_5_to_15():
    c = draw_counters(110_000, 5, 15, np.random.default_rng(0))
    assert c.min() == 5 and c.max() == 15
    freq = np.bincount(c - 5, minlength=11) / c.size
    p = 1 / 11
    assert np.all(np.abs(freq - p) <= Z * np.sqrt(p * (1 - p) / c.size))


def test_reservation_is_reselected_exactly_when_its_counter_runs_out():
    sps = Sps(Cv2xConfig(keep_probability=0.0))
    rng = np.random.default_rng(0)
    n_tx = 50
    sps.reset(1, n_tx)
    x, y = np.linspace(0, 500, n_tx)[None], np.zeros((1, n_tx))
    active = np.ones((1, n_tx), bool)
    sps.select(active, x, y, rng)
    intervals, since = [], np.zeros(n_tx, int)
    for _ in range(600):
        before = sps.counter.copy()
        sps.advance(active, x, y, rng)
        since += 1
        restarted = sps.counter[0] > before[0] - 1  # a fresh counter was drawn
        intervals += list(since[restarted])
        since[restarted] = 0
    intervals = np.array(intervals)
    assert intervals.min() >= 5 and intervals.max() <= 15
    assert abs(intervals.mean() - 10.0) < 0.3


def test_kept_reservation_does_not_move():
    sps = Sps(Cv2xConfig(keep_probability=1.0))
    rng = np.random.default_rng(0)
    sps.reset(2, 20)
    x, y = np.tile(np.arange(20.0), (2, 1)), np.zeros((2, 20))
    active = np.ones((2, 20), bool)
    sps.initial_allocation(active, x, y, rng)
    first = sps.resource.copy()
    for _ in range(100):
        sps.advance(active, x, y, rng)
        assert (sps.counter >= 0).all() and (sps.counter <= 15).all()
    np.testing.assert_array_equal(sps.resource, first)


def test_sensing_picks_uniformly_among_the_least_used_fifth():
    energy = np.tile(np.arange(400.0)[::-1], (5000, 1))  # resource 399 is the least used
    pick = choose_by_sensing(energy, 0.2, np.random.default_rng(0))
    assert pick.min() >= 320
    counts = np.bincount(pick - 320, minlength=80)
    assert counts.min() > 0.4 * pick.size / 80


def test_sensing_avoids_occupied_resources_while_free_ones_remain():
    sps = Sps(Cv2xConfig())
    rng = np.random.default_rng(0)
    n_envs = 50
    sps.reset(n_envs, 301)
    sps.resource[:, :300] = np.arange(300)
    x = rng.uniform(0, 1000, (n_envs, 301))
    chooser = np.zeros((n_envs, 301), bool)
    chooser[:, 300] = True
    sps.select(chooser, x, np.zeros_like(x), rng)
    assert (sps.resource[:, 300] >= 300).all()


def test_sensing_choice_is_uniform_over_free_resources_and_may_keep_its_own():
    sps = Sps(Cv2xConfig())
    rng = np.random.default_rng(1)
    n_envs = 4000
    sps.reset(n_envs, 321)
    sps.resource[:, :320] = np.arange(320)
    sps.resource[:, 320] = 320  # the chooser holds 320 alone: free for it, with 321..399
    x = np.tile(np.arange(321.0), (n_envs, 1))
    chooser = np.zeros((n_envs, 321), bool)
    chooser[:, 320] = True
    sps.select(chooser, x, np.zeros_like(x), rng)
    pick = sps.resource[:, 320]
    assert pick.min() >= 320
    counts = np.bincount(pick - 320, minlength=80)
    expected = n_envs / 80
    assert np.all(np.abs(counts - expected) <= Z * np.sqrt(expected))


def test_sensing_on_a_full_channel_reuses_the_farthest_resources():
    sps = Sps(Cv2xConfig())
    rng = np.random.default_rng(0)
    n_envs = 50
    sps.reset(n_envs, 401)
    sps.resource[:, 1:] = np.arange(400)
    x = np.tile(np.concatenate([[0.0], 10.0 + np.arange(400.0)]), (n_envs, 1))  # resource k at 10 + k m
    chooser = np.zeros((n_envs, 401), bool)
    chooser[:, 0] = True
    sps.select(chooser, x, np.zeros_like(x), rng)
    assert (sps.resource[:, 0] >= 320).all()


def test_initial_allocation_rarely_shares_resources_on_a_light_channel():
    sps = Sps(Cv2xConfig())
    sps.reset(20, 100)
    x = np.tile(np.linspace(0, 1000, 100), (20, 1))
    sps.initial_allocation(np.ones((20, 100), bool), x, np.zeros_like(x), np.random.default_rng(0))
    shared = [100 - np.unique(r).size for r in sps.resource]
    assert np.mean(shared) < 3  # uniform random choices would share ~11 per env


# --------------------------------------------------------------------------- background traffic
def test_numpy_background_density_lanes_and_window():
    traffic = BackgroundConfig(per_km=30.0, lanes=3, speed_mps=12.0)
    bg = NumpyBackground(traffic, 3.5, 0.1, window_m=1000.0)
    assert bg.n_vehicles == 90
    np.testing.assert_allclose(lane_offsets_m(3, 3.5), [3.5, -3.5, 7.0])
    centre = np.array([0.0, 500.0])
    scene = bg.reset(centre, np.random.default_rng(0))
    np.testing.assert_allclose(np.unique(scene.y_m), [-3.5, 3.5, 7.0])
    for t in range(300):
        scene = bg.step(centre + 5.0 * t * 0.1)  # the platoon drives slower than the background
        rel = scene.x_m - (centre + 5.0 * t * 0.1)[:, None]
        assert (rel >= -500.0).all() and (rel < 500.0).all()


def test_background_per_km_adds_interferers_to_the_channel():
    ch = Cv2xChannel(Cv2xConfig(), 0.1, BackgroundConfig(per_km=25.0))
    ch.reset(2, 6, np.random.default_rng(0))
    ch.transmit(0, np.tile(-13.5 * np.arange(6), (2, 1)))
    assert ch.sps.resource.shape == (2, 6 + 50)
    assert (ch.sps.resource >= 0).all()


def test_too_many_resource_blocks_for_the_bandwidth_is_a_recipe_error():
    with pytest.raises(RecipeError, match="RBs"):
        Cv2xChannel(Cv2xConfig(subchannels=6, rbs_per_subchannel=10), 0.1)


def test_sumo_background_may_change_size_and_keeps_the_platoon_reservations():
    ch = Cv2xChannel(Cv2xConfig(reselection_min=10_000, reselection_max=10_000), 0.1)
    ch.reset(2, 3, np.random.default_rng(0))
    pos = np.tile([30.0, 15.0, 0.0], (2, 1))

    def bg(k: int) -> Background:
        x = np.tile(np.linspace(-200, 200, k), (2, 1))
        return Background(x_m=x, y_m=np.full_like(x, 3.5), valid=np.ones_like(x, dtype=bool))

    ch.transmit(0, pos, bg(2))
    platoon = ch.sps.resource[:, :3].copy()
    shadow = ch.shadow_pp_db.copy()
    for t, k in enumerate([5, 5, 0, 4], start=1):
        out = ch.transmit(t, pos, bg(k))
        assert out.delivered.shape == (2, 3, 3)
        assert ch.sps.resource.shape == (2, 3 + k) and (ch.sps.resource >= 0).all()
        np.testing.assert_array_equal(ch.sps.resource[:, :3], platoon)
    np.testing.assert_array_equal(ch.shadow_pp_db, shadow)  # nobody moved: platoon shadowing frozen


def test_unique_ints_is_np_unique_with_inverse():
    from dct.channel.cv2x import unique_ints

    rng = np.random.default_rng(0)
    for n, bound in [(0, 5), (1, 1), (6, 160), (300, 40), (50, 5000)]:
        values = rng.integers(0, bound, n)
        keys, inverse = unique_ints(values, bound)
        want_keys, want_inverse = np.unique(values, return_inverse=True)
        np.testing.assert_array_equal(keys, want_keys)
        np.testing.assert_array_equal(inverse, want_inverse)
        np.testing.assert_array_equal(keys[inverse], values)
