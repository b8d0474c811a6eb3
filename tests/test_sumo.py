"""SUMO backend: parity with the numpy twin, SUMO's collision oracle, resets, isolation, background, lifecycle."""

from __future__ import annotations

import numpy as np
import pytest

libsumo = pytest.importorskip("libsumo")

from dct.controllers.factory import make_controller  # noqa: E402
from dct.core.errors import RecipeError, SimCrashed  # noqa: E402
from dct.data.leaders import resolve_profile  # noqa: E402
from dct.loops.env import EpisodeSpec, VecPlatoonEnv  # noqa: E402
from dct.loops.validate import check_recipe  # noqa: E402
from dct.record.messages import step_messages  # noqa: E402
from dct.sim.sumo_backend import SumoSimulator  # noqa: E402
from dct.sim.sumo_net import RoadLayout, TrafficSpec, build_network  # noqa: E402
from tests.helpers import make_recipe  # noqa: E402

pytestmark = pytest.mark.sumo
PROFILE = "i80_0400_veh2139"


@pytest.fixture(scope="module", autouse=True)
def sumo_cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DCT_CACHE_DIR", str(tmp_path_factory.mktemp("dct-cache")))
        yield


def _recipe(backend: str, **sections):
    sim = {"backend": backend, **sections.pop("sim", {})}
    sections.setdefault("safety", {"enabled": False})  # these tests drive vehicles into each other on purpose
    return make_recipe(sim=sim, **sections)


def _specs(recipe, offsets):
    prof = resolve_profile(PROFILE, recipe.leader, recipe.platoon.dt_s)
    return [EpisodeSpec(prof, off) for off in offsets]


def _rollout(recipe, offsets, commands=None, steps=600, controller=True, next_offsets=None, override=None):
    """Run one vector env; commands (T, E, N-1) are added to the controller's (or used alone), and
    override (T, E, N-1) replaces them where it is not NaN."""
    env = VecPlatoonEnv(recipe, n_envs=len(offsets), seed=0)
    try:
        ctl = make_controller(recipe)
        ctl.reset(env.E, env.N)
        obs = env.reset(_specs(recipe, offsets))
        first = obs.position_m.copy()
        trace = {"position": [], "speed": [], "gap": [], "collided": [], "terminated": [], "sumo_speed": []}
        nxt = None if next_offsets is None else _specs(recipe, next_offsets)
        for k in range(steps):
            u = ctl.act(obs)[0] if controller else np.zeros((env.E, env.N - 1))
            if commands is not None:
                u = u + commands[k]
            if override is not None:
                u = np.where(np.isnan(override[k]), u, override[k])
            res = env.step(u, next_specs=nxt)
            obs = res.obs
            trace["position"].append(res.arrays.position_m)
            trace["speed"].append(res.arrays.speed_mps)
            trace["gap"].append(res.arrays.gap_m)
            trace["collided"].append(res.arrays.collided)
            trace["terminated"].append(res.terminated)
            if isinstance(env.sim, SumoSimulator):
                trace["sumo_speed"].append(env.sim.reported_speed_mps())
        out = {k: np.array(v) for k, v in trace.items()}
        out["first"] = first
        return out
    finally:
        env.close()


def _assert_same(a, b, atol=1e-6):
    for key in ("position", "speed", "gap"):
        np.testing.assert_allclose(a[key], b[key], rtol=0, atol=atol, err_msg=key)


# --------------------------------------------------------------------------- parity with the numpy twin
@pytest.mark.slow
def test_parity_path_cacc_full_episode():
    num = _rollout(_recipe("numpy"), [0])
    sumo = _rollout(_recipe("sumo"), [0])
    assert num["position"].shape == (600, 1, 6)
    assert not num["terminated"].any() and not sumo["terminated"].any()
    assert np.ptp(num["position"][:, 0, 0]) > 300  # the leader really drove the profile
    _assert_same(num, sumo)
    # SUMO applied every commanded speed exactly (speed mode 0)
    np.testing.assert_array_equal(sumo["sumo_speed"], sumo["speed"])


@pytest.mark.slow
def test_parity_random_commands():
    rng = np.random.default_rng(7)
    commands = rng.uniform(-3.0, 3.0, size=(600, 2, 5))
    commands[:, :, -1] -= 2.0  # the last follower ends up standing still: speeds clipped at 0 too
    recipe_n = _recipe("numpy", platoon={"init_gap_noise_m": 1.0})
    recipe_s = _recipe("sumo", platoon={"init_gap_noise_m": 1.0})
    num = _rollout(recipe_n, [0, 40], commands, controller=False)
    sumo = _rollout(recipe_s, [0, 40], commands, controller=False)
    assert (num["speed"][:, :, -1] == 0).sum() > 50
    _assert_same(num, sumo)


# --------------------------------------------------------------------------- collisions
@pytest.mark.slow
def test_late_braking_follower_collides_in_sumo():
    late = np.full((200, 1, 5), np.nan)
    late[:, 0, -1] = 3.0  # the last follower never brakes; the others drive PATH CACC
    sumo = _rollout(_recipe("sumo"), [0], steps=200, override=late)
    num = _rollout(_recipe("numpy"), [0], steps=200, override=late)
    hit = np.flatnonzero(sumo["terminated"][:, 0])
    assert hit.size > 0
    k = hit[0]
    assert sumo["collided"][k, 0] and not sumo["collided"][:k].any()
    assert sumo["gap"][k, 0, -1] < 0 <= sumo["gap"][k - 1, 0, -1]  # bumpers overlap for the first time
    assert np.flatnonzero(num["terminated"][:, 0])[0] == k  # the twin's gap <= 0 rule agrees


def test_collision_reaches_platoon_state_message():
    recipe = _recipe("sumo")
    env = VecPlatoonEnv(recipe, n_envs=1, seed=0)
    try:
        env.reset(_specs(recipe, [0]))
        for _ in range(300):
            u = np.zeros((1, 5))
            u[0, -1] = 3.0
            u[0, :-1] = -3.0
            res = env.step(u)
            if res.terminated[0]:
                break
        assert res.terminated[0] and not res.truncated[0]
        assert step_messages(res.arrays, 0)["/platoon/state"]["collided"] is True
    finally:
        env.close()


def test_sumo_registers_physical_overlap_only():
    sim = SumoSimulator(_recipe("sumo", platoon={"n_vehicles": 2}), 1, 0)
    try:
        for gap_m, expect in [(0.01, False), (1e-6, False), (-5e-4, True), (-0.01, True)]:
            pos = np.array([[300.0, 300.0 - 4.5 - gap_m]])
            sim.reset(np.array([True]), pos, np.zeros((1, 2)))
            got, hit = sim.step(np.zeros((1, 2)))
            np.testing.assert_array_equal(got, pos)
            assert bool(hit[0]) is expect, gap_m
    finally:
        sim.close()


# --------------------------------------------------------------------------- resets and isolation
def test_reset_twice_gives_identical_episodes():
    recipe = _recipe("sumo")
    env = VecPlatoonEnv(recipe, n_envs=1, seed=0)
    rng = np.random.default_rng(1)
    commands = rng.uniform(-1.0, 1.0, size=(80, 1, 5))
    try:
        runs = []
        for _ in range(2):
            obs = env.reset(_specs(recipe, [30]))
            first = (obs.position_m.copy(), obs.speed_mps.copy(), obs.held[..., :3].copy(), obs.age_ms.copy())
            positions = [env.step(commands[k]).arrays.position_m for k in range(80)]
            runs.append((first, np.array(positions)))
    finally:
        env.close()
    (f1, p1), (f2, p2) = runs
    for a, b in zip(f1, f2, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(p1, p2)  # the second episode in the same SUMO run replays the first


@pytest.mark.slow
def test_same_seed_same_first_observation_with_gap_noise():
    recipe = _recipe("sumo", platoon={"init_gap_noise_m": 2.0})
    firsts = [_rollout(recipe, [0, 10], steps=1)["first"] for _ in range(2)]
    np.testing.assert_array_equal(firsts[0], firsts[1])
    assert not np.allclose(np.diff(firsts[0], axis=1), np.diff(firsts[0], axis=1)[:, :1])


@pytest.mark.slow
def test_four_platoons_do_not_influence_each_other():
    offsets = [0, 20, 40, 60]
    recipe = _recipe("sumo")
    cmds = np.full((300, 4, 5), np.nan)
    cmds[:, 2, -1] = 3.0  # env 2 crashes early and restarts (a partial reset amid running envs)
    together = _rollout(recipe, offsets, steps=300, next_offsets=offsets, override=cmds)
    crash = np.flatnonzero(together["terminated"][:, 2])
    assert crash.size > 0 and not together["terminated"][:, [0, 1, 3]].any()
    for e in (0, 1, 3):
        alone = _rollout(recipe, [offsets[e]], steps=300, override=cmds[:, e : e + 1])
        for key in ("position", "speed", "gap"):
            np.testing.assert_array_equal(together[key][:, e], alone[key][:, 0], err_msg=f"env {e} {key}")
    # after its crash env 2 restarts exactly where a fresh episode begins
    alone2 = _rollout(recipe, [offsets[2]], steps=1, override=cmds[:, 2:3])
    k = crash[0]
    np.testing.assert_array_equal(together["position"][k + 1, 2], alone2["position"][0, 0])


# --------------------------------------------------------------------------- background traffic
@pytest.mark.slow
def test_background_traffic_on_neighbouring_lanes_only():
    traffic = {"per_km": 20.0, "lanes": 2, "speed_mps": 8.0, "in_sumo": True}
    recipe = _recipe("sumo", sim={"background": traffic})
    sim = SumoSimulator(recipe, 2, 0)
    try:
        bg = sim.background()
        assert bg.x_m.shape == bg.y_m.shape == bg.valid.shape and bg.x_m.shape[0] == 2
        assert np.all(np.abs(bg.valid.sum(axis=1) - 2 * 20) <= 2)  # 20 per km on each of the two lanes
        assert set(np.unique(bg.y_m[bg.valid])) == {-3.5, 3.5}  # one lane each side of the platoon lane
        x0 = bg.x_m.copy()
        for _ in range(50):
            sim.step(np.full((2, 6), 10.0))
        bg = sim.background()
        assert bg.x_m.shape[1] == x0.shape[1]  # fixed slots: the channel keeps per-vehicle state
        moved = (bg.x_m - x0)[bg.valid & (bg.x_m > x0)]
        assert moved.size > 30 and 20.0 < np.median(moved) < 45.0  # about 5 s at <= 8 m/s
        assert np.all((bg.x_m[bg.valid] >= 0) & (bg.x_m[bg.valid] <= 1000))
    finally:
        sim.close()
    # the platoon lane is closed to background traffic: trajectories equal the twin's
    sumo = _rollout(recipe, [0], steps=200)
    num = _rollout(_recipe("numpy"), [0], steps=200)
    _assert_same(num, sumo)


def test_a_dense_background_is_all_on_the_road_after_the_first_step():
    """At 100 vehicles per km of a lane (a 10 m spacing, shorter than the gap a follower needs at 8 m/s)
    SUMO inserts every initial vehicle; added back to front, all but the first on each lane stalled."""
    recipe = _recipe("sumo", sim={"background": {"per_km": 100.0, "lanes": 2, "speed_mps": 8.0, "in_sumo": True}})
    sim = SumoSimulator(recipe, 1, 0)
    try:
        on_road = [vid for vid in libsumo.vehicle.getIDList() if vid.startswith("bg")]
        assert len(on_road) == 2 * 100 and not libsumo.simulation.getPendingVehicles()
        assert sim.background().valid.sum() == 2 * 100
    finally:
        sim.close()


def test_a_background_denser_than_a_jam_is_refused_before_sumo_starts():
    recipe = _recipe("sumo", sim={"background": {"per_km": 150.0, "lanes": 2, "in_sumo": True}})
    with pytest.raises(RecipeError, match=r"sim.background.per_km: 150 vehicles per km of a lane do not fit .*at most 143"):
        SumoSimulator(recipe, 1, 0)
    assert not libsumo.simulation.isLoaded()
    with pytest.raises(RecipeError, match="do not fit"):
        check_recipe(recipe)


def test_background_lateral_offsets_follow_lane_changes():
    recipe = _recipe("sumo", sim={"background": {"per_km": 30.0, "lanes": 3, "in_sumo": True}})
    sim = SumoSimulator(recipe, 1, 0)
    try:
        for _ in range(100):
            sim.step(np.full((1, 6), 5.0))
        bg = sim.background()
        ys = set(np.unique(bg.y_m[bg.valid]))
        assert ys <= {-3.5, 3.5, 7.0} and {-3.5, 3.5} <= ys  # platoon lane 1 of lanes 0..3
        lanes = {vid: libsumo.vehicle.getLaneIndex(vid) for vid in sim._bg_slot}
        for vid, (e, s) in sim._bg_slot.items():
            assert bg.y_m[e, s] == (lanes[vid] - 1) * 3.5
    finally:
        sim.close()


# --------------------------------------------------------------------------- road length check
def test_road_length_check_rejects_short_road_and_accepts_long_one():
    with pytest.raises(RecipeError, match=r"road_length_m: .*needs a road of at least (\d+) m") as info:
        check_recipe(_recipe("sumo", sim={"road_length_m": 300}))
    need = float(info.value.args[0].split("at least ")[1].split(" m")[0])
    assert 300 < need < 1000
    notes = check_recipe(_recipe("sumo", sim={"road_length_m": need + 1}))
    assert any("road" in n for n in notes)
    check_recipe(_recipe("numpy", sim={"road_length_m": 300}))  # the twin has no road to leave


# --------------------------------------------------------------------------- lifecycle and errors
def test_close_leaves_nothing_running_and_a_new_run_starts():
    recipe = _recipe("sumo")
    sim = SumoSimulator(recipe, 1, 0)
    sim.close()
    sim.close()  # idempotent
    assert not libsumo.simulation.isLoaded()
    with pytest.raises(SimCrashed, match="not running"):
        sim.step(np.zeros((1, 6)))
    again = SumoSimulator(recipe, 1, 0)
    try:
        pos, hit = again.step(np.ones((1, 6)))
        assert pos.shape == (1, 6) and not hit.any()
    finally:
        again.close()


def test_second_simulator_closes_the_first():
    recipe = _recipe("sumo")
    first = SumoSimulator(recipe, 1, 0)
    second = SumoSimulator(recipe, 2, 0)
    try:
        with pytest.raises(SimCrashed, match="another SumoSimulator"):
            first.step(np.zeros((1, 6)))
        assert second.step(np.zeros((2, 6)))[0].shape == (2, 6)
    finally:
        second.close()
        first.close()
    assert not libsumo.simulation.isLoaded()


def test_sumo_error_becomes_sim_crashed_with_command_and_seed():
    recipe = _recipe("sumo", sim={"sumo": {"extra_args": ["--no-such-option", "1"]}})
    with pytest.raises(SimCrashed) as info:
        SumoSimulator(recipe, 1, 5)
    assert "--no-such-option" in info.value.command and info.value.seed == 5
    assert not libsumo.simulation.isLoaded()


def test_negative_or_nan_speed_is_a_crash_before_sumo_moves():
    sim = SumoSimulator(_recipe("sumo", platoon={"n_vehicles": 3}), 1, 0)
    try:
        pos = np.array([[300.0, 290.0, 280.0]])
        sim.reset(np.array([True]), pos, np.zeros((1, 3)))
        for bad in (-1e-9, np.nan, -np.inf):
            with pytest.raises(SimCrashed, match="negative or NaN speed"):
                sim.step(np.array([[10.0, 10.0, bad]]))
        assert libsumo.simulation.getTime() == pytest.approx(sim.cfg.dt_s)  # only _populate's step ran
        got, hit = sim.step(np.array([[0.0, -0.0, 10.0]]))  # zero of either sign is a valid stop
        np.testing.assert_array_equal(got[0, :2], pos[0, :2])
        assert got[0, 2] == pytest.approx(280.0 + 10.0 * sim.cfg.dt_s) and not hit.any()
        with pytest.raises(SimCrashed, match="shape"):
            sim.step(np.zeros((1, 2)))
    finally:
        sim.close()


def test_vehicle_leaving_the_road_is_a_crash():
    sim = SumoSimulator(_recipe("sumo", sim={"road_length_m": 200}), 1, 3)
    try:
        sim.reset(np.array([True]), np.array([[195.0, 185, 175, 165, 155, 145]]), np.zeros((1, 6)))
        with pytest.raises(SimCrashed, match="left the road") as info:
            for _ in range(20):
                sim.step(np.full((1, 6), 10.0))
        assert info.value.seed == 3 and info.value.command[0].endswith("sumo")
        with pytest.raises(SimCrashed, match="leave the"):
            sim.reset(np.array([True]), np.array([[250.0, 240, 230, 220, 210, 200]]), np.zeros((1, 6)))
    finally:
        sim.close()


def test_fcd_output_is_written(tmp_path):
    fcd = tmp_path / "fcd.xml"
    sim = SumoSimulator(_recipe("sumo"), 1, 0, fcd_path=fcd)
    sim.reset(np.array([True]), np.array([[100.0, 90, 80, 70, 60, 50]]), np.zeros((1, 6)))
    for _ in range(5):
        sim.step(np.full((1, 6), 10.0))
    sim.close()
    text = fcd.read_text()
    assert "<fcd-export" in text and 'id="p0.5"' in text and "</fcd-export>" in text


@pytest.mark.slow
def test_network_cache_is_reused_and_keyed_by_parameters(tmp_path):
    layout, traffic = RoadLayout(3, 500.0, background_lanes=2), TrafficSpec(background_per_km=10.0)
    files = build_network(layout, traffic, root=tmp_path)
    stamp = files.net.stat().st_mtime_ns
    assert build_network(layout, traffic, root=tmp_path) == files
    assert files.net.stat().st_mtime_ns == stamp
    other = build_network(RoadLayout(3, 600.0, background_lanes=2), traffic, root=tmp_path)
    assert other.folder != files.folder
    net = files.net.read_text()
    assert net.count('<edge id="road') == 3 and 'length="500.000000"' in net
    assert "bg2_2" in files.routes.read_text() and "bg2_1" not in files.routes.read_text()


@pytest.mark.slow  # spawns a process
def test_loading_the_sumo_backend_prints_nothing() -> None:
    # libsumo prints a warning on import when the installed pyarrow is not the one it was built against
    # (pyproject pins the matching pyarrow); on stdout, it would land in every SUMO `dct` command's output
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", "import dct.sim.sumo_backend"], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0 and done.stdout == "" and done.stderr == "", (done.stdout, done.stderr)
