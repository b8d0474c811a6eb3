"""Leader profiles: bundled data, CSV and raw NGSIM loaders, synthetic generator, windows."""

import numpy as np
import pytest

from dct.core.errors import LeaderProfileError
from dct.core.recipe import LeaderConfig, SyntheticLeaderConfig
from dct.data.leaders import (
    FT_TO_M,
    bundled_profiles,
    load_csv,
    load_ngsim_raw,
    resolve_profile,
    synthetic_profiles,
)

FIXTURE = "tests/fixtures/ngsim_raw_small.csv"


def test_six_bundled_profiles_load_with_their_readme_figures():
    names = bundled_profiles()
    assert len(names) == 6 and "i80_0400_veh2139" in names
    p = resolve_profile("i80_0400_veh2139", LeaderConfig(), 0.1)
    assert p.steps == 681
    assert p.speed_mps.mean() == pytest.approx(6.22, abs=0.01)
    assert p.speed_mps.min() == pytest.approx(2.61, abs=0.01)


def test_csv_without_accel_derives_it_and_resamples(tmp_path):
    f = tmp_path / "lead.csv"
    t = np.arange(0, 10.01, 0.2)
    f.write_text("t_s,speed_mps\n" + "\n".join(f"{x:.1f},{5 + 0.5 * x:.3f}" for x in t))
    p = load_csv(f, dt_s=0.1)
    assert p.steps == 101
    np.testing.assert_allclose(p.accel_mps2, 0.5, atol=1e-9)
    assert p.speed_mps[1] == pytest.approx(5.05)


def test_csv_errors_are_leader_profile_errors(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,v\n0,1\n")
    with pytest.raises(LeaderProfileError, match="expected columns"):
        load_csv(bad)
    with pytest.raises(LeaderProfileError, match="not found"):
        load_csv(tmp_path / "missing.csv")
    with pytest.raises(LeaderProfileError, match="raw NGSIM"):
        load_csv(FIXTURE)


def test_csv_columns_in_any_order_with_extras_and_blank_lines_read_their_values(tmp_path):
    f = tmp_path / "lead.csv"
    f.write_text("note,speed_mps,accel_mps2,t_s\nx,5.0,0.5,0.0\n\ny,5.1,0.5,0.2,extra\nz,5.2,0.5,0.4\n")
    p = load_csv(f, dt_s=0.2)
    np.testing.assert_array_equal(p.speed_mps, [5.0, 5.1, 5.2])
    np.testing.assert_array_equal(p.accel_mps2, [0.5, 0.5, 0.5])
    short = tmp_path / "short.csv"  # a row without its accel cell: the accel is derived instead
    short.write_text("t_s,speed_mps,accel_mps2\n0.0,5.0,1.0\n0.2,5.2\n")
    np.testing.assert_allclose(load_csv(short, dt_s=0.2).accel_mps2, 1.0)
    cut = tmp_path / "cut.csv"  # a row without its speed: an error naming the file
    cut.write_text("t_s,speed_mps\n0.0,5.0\n0.2\n")
    with pytest.raises(LeaderProfileError, match="malformed row"):
        load_csv(cut)


def test_raw_ngsim_vehicle_is_extracted_sorted_and_converted_from_feet():
    p = load_ngsim_raw(FIXTURE, vehicle_id=9)
    assert p.steps == 31
    expected = (30.0 + 2.0 * np.sin(np.arange(31) / 5)) * FT_TO_M
    np.testing.assert_allclose(p.speed_mps, expected, atol=1e-4)
    with pytest.raises(LeaderProfileError, match="no rows"):
        load_ngsim_raw(FIXTURE, vehicle_id=99)
    cfg = LeaderConfig(ngsim_vehicle_id=7)
    assert resolve_profile(FIXTURE, cfg, 0.1).speed_mps[0] == pytest.approx(20.0 * FT_TO_M, abs=1e-4)


def test_synthetic_profiles_are_seeded_bounded_and_distinct():
    cfg = SyntheticLeaderConfig(count=3, duration_s=80.0, accel_limit_mps2=1.5)
    a, b, c = synthetic_profiles(cfg, 1), synthetic_profiles(cfg, 1), synthetic_profiles(cfg, 2)
    np.testing.assert_array_equal(a[0].speed_mps, b[0].speed_mps)
    assert not np.allclose(a[0].speed_mps, c[0].speed_mps)
    for p in a:
        assert p.steps == 801
        assert np.all(p.speed_mps >= 0)
        assert np.max(np.abs(np.diff(p.speed_mps))) <= 1.5 * 0.1 + 1e-12
        assert p.speed_mps.std() > 0.5  # it really goes stop-and-go


def test_window_bounds():
    p = resolve_profile("i80_0400_veh348", LeaderConfig(), 0.1)
    v, a = p.window(600, 0)
    assert len(v) == len(a) == 601
    with pytest.raises(LeaderProfileError, match="needs"):
        p.window(600, p.max_offset(600) + 1)
    with pytest.raises(LeaderProfileError, match="neither a bundled"):
        resolve_profile("nope", LeaderConfig(), 0.1)


def test_synthetic_defaults_unchanged_by_the_wide_options():
    # the quickstart's training leaders must not move when the new options are off: pinned digest of main's
    cfg = SyntheticLeaderConfig(count=2, duration_s=30.0)
    speeds = np.concatenate([p.speed_mps for p in synthetic_profiles(cfg, 7)])
    assert speeds.shape == (602,)
    assert round(float(speeds.sum()), 6) == 4033.678565


def test_synthetic_wide_distribution_covers_speeds_and_brakes_hard():
    cfg = SyntheticLeaderConfig(
        count=40, duration_s=120.0, mean_speed_range_mps=(2.0, 26.0), wave_amplitude_mps=3.0,
        brakes_per_minute=2.0, accel_limit_mps2=2.0, brake_limit_mps2=3.0,
    )
    profiles = synthetic_profiles(cfg, 3)
    means = np.array([p.speed_mps.mean() for p in profiles])
    assert means.min() < 8.0 and means.max() > 20.0  # the draw spans the range, not one regime
    dv = np.concatenate([np.diff(p.speed_mps) for p in profiles])
    assert dv.max() <= 2.0 * 0.1 + 1e-12 and dv.min() >= -3.0 * 0.1 - 1e-12
    assert (dv < -2.0 * 0.1 - 1e-9).mean() > 0.005  # brakes harder than the accel limit actually happen
    with pytest.raises(ValueError, match="low <= high"):
        SyntheticLeaderConfig(mean_speed_range_mps=(10.0, 5.0))


def test_synthetic_share_weighs_the_draw_and_unset_keeps_the_uniform_stream():
    from dct.core.errors import RecipeError
    from dct.data.leaders import draw_profile, draw_weights, training_profiles
    from tests.helpers import make_recipe

    def leader(**synthetic):
        return make_recipe(leader={"source": "mixed", "synthetic": {"count": 4, **synthetic}}).leader

    uniform = leader()
    pool = training_profiles(uniform, 0.1, seed=0)
    assert len(pool) == 5 and draw_weights(uniform, pool) is None
    # unset: the same stream as the draw before weights existed, so old recipes keep their episodes
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    assert [draw_profile(pool, None, a).name for _ in range(50)] == [pool[int(b.integers(5))].name for _ in range(50)]

    w = draw_weights(leader(share=0.25), pool)
    assert w.sum() == pytest.approx(1.0) and w[0] == pytest.approx(0.75) and w[1:] == pytest.approx([0.0625] * 4)
    rng = np.random.default_rng(0)
    drawn = [draw_profile(pool, w, rng).name.startswith("synthetic") for _ in range(4000)]
    assert np.mean(drawn) == pytest.approx(0.25, abs=0.03)  # uniform would give 0.8
    with pytest.raises(RecipeError, match="needs leader.source: mixed"):
        make_recipe(leader={"synthetic": {"share": 0.5}})
    with pytest.raises(RecipeError, match="at least one of leader.profiles"):
        make_recipe(leader={"source": "mixed", "profiles": [], "synthetic": {"share": 0.5}})
