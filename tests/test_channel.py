"""Ideal, abstract and impaired channels, the factory, and the statistics behind `dct channel`."""

from __future__ import annotations

import numpy as np
import pytest

from dct.channel.abstract import AbstractChannel, LossProcess, sample_delay_ms
from dct.channel.cv2x import Cv2xChannel
from dct.channel.factory import make_channel
from dct.channel.ideal import IdealChannel
from dct.channel.impair import ImpairedChannel
from dct.channel.report import (
    channel_report,
    delay_histogram,
    loss_by_hop,
    loss_runs,
    mean_burst_length,
    pdr_by_distance,
)
from dct.core.recipe import (
    AbstractChannelConfig,
    ChannelConfig,
    DelayConfig,
    ImpairConfig,
    LossConfig,
    Recipe,
)

Z = 4.5  # two-sided z for the statistical checks: false alarm ~ 7e-6


def run(ch, n_envs: int, n: int, steps: int, seed: int = 0):
    ch.reset(n_envs, n, np.random.default_rng(seed))
    pos = np.zeros((n_envs, n))
    out = [ch.transmit(t, pos) for t in range(steps)]
    return np.stack([o.delivered for o in out]), np.stack([o.delay_ms for o in out])


def test_ideal_delivers_everything_at_once():
    delivered, delay = run(IdealChannel(), 3, 4, 5)
    assert delivered.all()
    np.testing.assert_array_equal(delay, 0.0)


def test_bernoulli_loss_rate_within_binomial_confidence_interval():
    p = 0.2
    cfg = AbstractChannelConfig(loss=LossConfig(kind="bernoulli", p=p), delay=DelayConfig(kind="none"))
    delivered, delay = run(AbstractChannel(cfg), 8, 6, 500)
    off = ~np.eye(6, dtype=bool)
    lost = ~delivered[..., off]
    n = lost.size
    assert abs(lost.mean() - p) <= Z * np.sqrt(p * (1 - p) / n)
    d = np.arange(6)
    assert delivered[..., d, d].all()
    assert np.isnan(delay[..., off][lost]).all()


def test_gilbert_elliott_mean_burst_matches_one_over_p_bad_to_good():
    p_gb, p_bg = 0.05, 0.25
    cfg = AbstractChannelConfig(
        loss=LossConfig(kind="gilbert-elliott", p_good_to_bad=p_gb, p_bad_to_good=p_bg, loss_good=0.0,
                        loss_bad=1.0),
        delay=DelayConfig(kind="none"),
    )
    delivered, _ = run(AbstractChannel(cfg), 20, 4, 2000, seed=1)
    off = ~np.eye(4, dtype=bool)
    lost = ~delivered[..., off]  # (T, E, L)
    runs = loss_runs(lost.reshape(lost.shape[0], -1))
    se = np.sqrt(1 - p_bg) / p_bg / np.sqrt(runs.size)  # std of a geometric run length / sqrt(n)
    assert abs(runs.mean() - 1 / p_bg) <= Z * se + 0.02  # + truncation of runs at the episode end
    pi_bad = p_gb / (p_gb + p_bg)
    assert abs(lost.mean() - pi_bad) < 0.01
    # Bursty: far longer runs than a Bernoulli channel of the same loss rate (mean 1/(1-p) = 1.2).
    assert runs.mean() > 3.0


def test_gilbert_elliott_starts_stationary():
    cfg = LossConfig(kind="gilbert-elliott", p_good_to_bad=0.1, p_bad_to_good=0.1)
    proc = LossProcess(cfg)
    proc.reset(200, 5, np.random.default_rng(0))
    first = proc.sample(np.random.default_rng(1))
    assert abs(first[:, ~np.eye(5, dtype=bool)].mean() - 0.5) < 0.03


@pytest.mark.parametrize(
    ("cfg", "mean", "low", "high"),
    [
        (DelayConfig(kind="constant", ms=42.0), 42.0, 42.0, 42.0),
        (DelayConfig(kind="uniform", low_ms=10.0, high_ms=30.0), 20.0, 10.0, 30.0),
        (DelayConfig(kind="exponential", mean_ms=25.0), 25.0, 0.0, np.inf),
        (DelayConfig(kind="none"), 0.0, 0.0, 0.0),
    ],
)
def test_delay_distributions(cfg, mean, low, high):
    d = sample_delay_ms(cfg, (20_000,), np.random.default_rng(0))
    assert d.min() >= low and d.max() <= high
    assert abs(d.mean() - mean) <= 0.02 * max(mean, 1.0)


def test_impair_adds_loss_and_delay_on_top_of_ideal():
    cfg = ImpairConfig(loss=LossConfig(kind="bernoulli", p=0.3), delay=DelayConfig(kind="constant", ms=50.0))
    delivered, delay = run(ImpairedChannel(IdealChannel(), cfg), 4, 5, 400)
    off = ~np.eye(5, dtype=bool)
    n = delivered[..., off].size
    assert abs((~delivered[..., off]).mean() - 0.3) <= Z * np.sqrt(0.21 / n)
    np.testing.assert_array_equal(delay[..., off][delivered[..., off]], 50.0)
    d = np.arange(5)
    assert delivered[..., d, d].all() and (delay[..., d, d] == 0).all()


def test_impair_on_cv2x_only_removes_packets_and_keeps_the_base_draws():
    cv2x = ChannelConfig(model="cv2x").cv2x
    base_delivered, base_delay = run(Cv2xChannel(cv2x, 0.1), 2, 4, 50, seed=3)
    # The impaired channel splits its rng, so compare against a base driven by the same split.
    rng = np.random.default_rng(3)
    base_rng, _ = rng.spawn(2)
    plain = Cv2xChannel(cv2x, 0.1)
    plain.reset(2, 4, base_rng)
    pos = np.zeros((2, 4))
    plain_out = [plain.transmit(t, pos) for t in range(50)]
    imp = ImpairedChannel(Cv2xChannel(cv2x, 0.1), ImpairConfig(
        loss=LossConfig(kind="bernoulli", p=0.5), delay=DelayConfig(kind="constant", ms=7.0)))
    imp.reset(2, 4, np.random.default_rng(3))
    imp_out = [imp.transmit(t, pos) for t in range(50)]
    for a, b in zip(plain_out, imp_out, strict=True):
        assert not (b.delivered & ~a.delivered).any()
        np.testing.assert_allclose(b.delay_ms[b.delivered & ~np.eye(4, dtype=bool)],
                                   a.delay_ms[b.delivered & ~np.eye(4, dtype=bool)] + 7.0)
        np.testing.assert_array_equal(a.sinr_db, b.sinr_db)
    assert base_delivered.shape == (50, 2, 4, 4) and base_delay.shape == (50, 2, 4, 4)


def test_factory_builds_each_model_and_wraps_impairments():
    assert isinstance(make_channel(ChannelConfig(model="ideal"), 0.1), IdealChannel)
    assert isinstance(make_channel(ChannelConfig(model="abstract"), 0.1), AbstractChannel)
    assert isinstance(make_channel(ChannelConfig(model="cv2x"), 0.1), Cv2xChannel)
    wrapped = make_channel(ChannelConfig(model="cv2x", impair={"delay": {"kind": "constant", "ms": 5}}), 0.1)
    assert isinstance(wrapped, ImpairedChannel) and isinstance(wrapped.base, Cv2xChannel)


def test_abstract_same_seed_same_output_different_seed_differs():
    cfg = AbstractChannelConfig()
    a = run(AbstractChannel(cfg), 2, 4, 30, seed=5)
    b = run(AbstractChannel(cfg), 2, 4, 30, seed=5)
    c = run(AbstractChannel(cfg), 2, 4, 30, seed=6)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


# --------------------------------------------------------------------------- report statistics
def test_loss_runs_counts_consecutive_losses_per_column():
    lost = np.array([[1, 0], [1, 1], [0, 1], [1, 1], [1, 0], [1, 0]], dtype=bool)  # (T, L)
    np.testing.assert_array_equal(np.sort(loss_runs(lost)), [2, 3, 3])
    assert mean_burst_length(lost) == pytest.approx(8 / 3)
    assert np.isnan(mean_burst_length(np.zeros((4, 2), dtype=bool)))


def test_pdr_by_distance_bins_and_loss_by_hop():
    dist = np.array([5.0, 5.0, 15.0, 15.0, 15.0, 99.0])
    ok = np.array([1, 0, 1, 1, 0, 1], dtype=bool)
    pdr, sent = pdr_by_distance(dist, ok, np.array([0.0, 10.0, 20.0, 30.0]))
    np.testing.assert_allclose(pdr[:2], [0.5, 2 / 3])
    assert np.isnan(pdr[2])
    np.testing.assert_array_equal(sent, [2, 3, 0])

    delivered = np.ones((10, 1, 3, 3), dtype=bool)
    delivered[:5, 0, 0, 1] = False  # a 1-hop link loses half
    delivered[:, 0, 2, 0] = False  # a 2-hop link loses everything
    np.testing.assert_allclose(loss_by_hop(delivered), [5 / 40, 10 / 20])


def test_delay_histogram_counts_delivered_only():
    edges, counts = delay_histogram(np.array([3.0, 12.0, 15.0, np.nan]), np.array([1, 1, 1, 0], dtype=bool))
    assert edges[0] == 0 and counts.sum() == 3 and counts[1] == 2


def test_channel_report_on_abstract_channel():
    recipe = Recipe.model_validate({
        "name": "t", "algo": {"name": "acc"},
        "channel": {"model": "abstract", "abstract": {"loss": {"kind": "bernoulli", "p": 0.25},
                                                      "delay": {"kind": "constant", "ms": 20}}},
    })
    rep = channel_report(recipe, steps=200, seed=0, n_envs=2)
    assert rep.hop_loss.shape == (5,)
    np.testing.assert_allclose(rep.hop_loss, 0.25, atol=0.06)
    assert rep.mean_delay_ms == pytest.approx(20.0)
    assert np.nanmax(np.abs(rep.pdr - 0.75)) < 0.1
    assert 0.6 < rep.pdr_at(300.0) < 0.9
    # CTHP at 8 m/s: gap 2 + 8 = 10 m, front-to-front 14.5 m per hop.
    np.testing.assert_allclose(rep.hop_distance_m, 14.5 * np.arange(1, 6))


def test_channel_report_on_cv2x_gives_delays_within_one_interval():
    recipe = Recipe.model_validate({"name": "t", "algo": {"name": "acc"},
                                    "channel": {"model": "cv2x"}, "sim": {"background": {"per_km": 20}}})
    rep = channel_report(recipe, steps=150, seed=0, n_envs=2)
    assert rep.model == "cv2x" and rep.background_per_km == 20
    assert 1 + 2 <= rep.mean_delay_ms <= 100 + 2
    assert rep.delay_edges_ms[-1] <= 120
    assert rep.pdr_at(5.0) > 0.9
