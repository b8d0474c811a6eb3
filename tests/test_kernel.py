"""sim.kernel: the numba twin of the mailbox and the C-V2X links gives the numpy reference's numbers bit for bit,
and a machine without numba runs the reference (or says in one line why an explicit numba cannot run)."""

from __future__ import annotations

import sys
from dataclasses import fields, is_dataclass
from pathlib import Path

import numpy as np
import pytest

from dct.analysis.metrics import run_metrics
from dct.channel.base import Transmission
from dct.channel.kernel import KernelUnavailable, resolve_kernel
from dct.channel.mailbox import Mailbox, NumbaMailbox
from dct.controllers.factory import make_controller
from dct.core.errors import DctError, RecipeError
from dct.core.recipe import load_recipe, recipe_from_dict
from dct.data.leaders import resolve_profile
from dct.loops.env import EpisodeSpec, VecPlatoonEnv
from dct.loops.evaluate import run_episodes
from dct.record.writer import NullRecorder

pytest.importorskip("numba")  # the dev extra installs it; the numba-less tests below block its import

ROOT = Path(__file__).resolve().parents[1]
PROFILE = "i80_0400_veh2139"


def arrays_of(x):
    """Every array of (nested) dataclasses, tuples and lists, in order; None as an empty array."""
    if is_dataclass(x):
        for f in fields(x):
            yield from arrays_of(getattr(x, f.name))
    elif isinstance(x, tuple | list):
        for item in x:
            yield from arrays_of(item)
    elif x is None:
        yield np.array([])
    else:
        yield np.asarray(x)


def assert_bit_identical(a, b):
    left, right = list(arrays_of(a)), list(arrays_of(b))
    assert len(left) == len(right)
    for u, v in zip(left, right, strict=True):
        assert u.dtype == v.dtype and u.shape == v.shape
        # bit for bit: the same bytes (NaN included), not merely close
        assert u.tobytes() == v.tobytes()


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_numba_mailbox_is_bit_identical_over_loss_delay_staleness_and_resets(seed):
    e, n, f, steps = 3, 5, 4, 1500
    rng = np.random.default_rng(seed)
    ref, fast = Mailbox(e, n, f, 0.1, 450.0), NumbaMailbox(e, n, f, 0.1, 450.0)
    held_from_flight = 0
    for t in range(steps):
        delivered = rng.random((e, n, n)) < 0.6
        delay_ms = np.where(delivered, rng.uniform(0.0, 700.0, (e, n, n)), np.nan)  # some beyond max_age
        if t % 5 == 0:  # whole steps of delay: the EPS edge of the arrival step
            delay_ms = np.round(delay_ms / 100.0) * 100.0
        tx = Transmission(delivered=delivered, delay_ms=delay_ms)
        samples = rng.standard_normal((e, n, f))
        if t % 211 == 0:
            mask = rng.random(e) < 0.5
            ref.reset(mask)
            fast.reset(mask)
        step = t if t % 3 else np.full(e, t)  # one tick for all envs, or an (E,) array
        ref.post(step, samples, tx)
        fast.post(step, samples, tx)
        assert ref.last_drop.tobytes() == fast.last_drop.tobytes()
        if t % 2:  # reads skip steps too: several ring slots fall due in one read
            a, b = ref.read(t), fast.read(t)
            assert_bit_identical(a, b)
            held_from_flight += int((a[2] & (a[1] > 0)).sum())
    assert held_from_flight > 1000  # delayed samples were held, so the ring was exercised


def env_recipe(kernel: str, channel: dict, n_envs: int, background_per_km: float = 0.0, lanes: int = 2,
               **sections):
    return recipe_from_dict({
        "name": "kernel", "algo": {"name": "acc"}, "channel": channel,
        "sim": {"backend": "numpy", "envs": n_envs, "kernel": kernel,
                "background": {"per_km": background_per_km, "lanes": lanes}},
        "leader": {"profiles": [PROFILE], "window_steps": 120},
        **sections,
    })


def drive(recipe, seed: int, steps: int, dtype=float, blackout_steps=None, scale_mps2: float = 1.5) -> list:
    """Every observation and StepResult of `steps` steps of random commands (of `dtype`, spread
    `scale_mps2`), episodes resetting; the odd envs' episodes black out over `blackout_steps`."""
    prof = resolve_profile(PROFILE, recipe.leader, recipe.platoon.dt_s)
    specs = [EpisodeSpec(prof, 15 * e, seed=e, blackout_steps=blackout_steps if e % 2 else None)
             for e in range(recipe.sim.envs)]
    env = VecPlatoonEnv(recipe, seed=seed)
    rng = np.random.default_rng(seed)
    out = [env.reset(specs)]
    for _ in range(steps):
        command = rng.normal(0.0, scale_mps2, (recipe.sim.envs, recipe.n_agents)).astype(dtype)
        out.append(env.step(command, next_specs=specs))
    env.close()
    return out


CV2X = {"model": "cv2x"}
LOSSY = {"model": "abstract", "max_age_ms": 400, "abstract": {
    "loss": {"kind": "gilbert-elliott", "p_good_to_bad": 0.1, "p_bad_to_good": 0.3, "loss_bad": 1.0},
    "delay": {"kind": "uniform", "low_ms": 0, "high_ms": 350}}}


@pytest.mark.parametrize(("channel", "per_km", "lanes"),
                         [(CV2X, 75.0, 2), (CV2X, 0.0, 2), (CV2X, 110.0, 4), (LOSSY, 0.0, 2)],
                         ids=["cv2x-75-veh-km", "cv2x-alone", "cv2x-crowded", "abstract-lossy-delayed"])
@pytest.mark.parametrize("seed", [0, 7])
def test_env_steps_are_bit_identical_under_both_kernels(channel, per_km, lanes, seed, monkeypatch):
    """Every observation and step record; on C-V2X with its SPS reselections (the crowded scene, 440
    background transmitters on 400 resources, makes them sense energies) and background interferers."""
    from dct.channel.cv2x_sps import NumbaSps

    settle, finished = NumbaSps.settle, []

    def spy(self, *args):  # did the kernel finish the step, or leave crowded rows to numpy's sensing?
        finished.append(args[5])  # sps_advance's `done`
        return settle(self, *args)

    monkeypatch.setattr(NumbaSps, "settle", spy)
    n_envs = 3
    ref = drive(env_recipe("numpy", channel, n_envs, per_km, lanes), seed, 300)
    fast = drive(env_recipe("numba", channel, n_envs, per_km, lanes), seed, 300)
    assert_bit_identical(ref, fast)
    last = ref[-1].arrays
    dropped = np.mean([r.arrays.dropped.mean() for r in ref[1:]])
    assert 0.001 < dropped < 0.9  # packets were lost, not all
    assert (ref[-1].obs.age_ms > 0).any()  # and samples were held while they aged
    if channel is CV2X:
        assert np.isfinite(last.sinr_db).sum() == n_envs * 6 * 5  # the links' SINR, NaN on the diagonal only
        assert any(finished)  # the kernel reselected on its own...
        assert (not all(finished)) == (lanes == 4)  # ...and, in the crowded scene only, handed rows to sensing


BERNOULLI = {"model": "abstract", "max_age_ms": 300, "abstract": {
    "loss": {"kind": "bernoulli", "p": 0.3}, "delay": {"kind": "exponential", "mean_ms": 60}}}


@pytest.mark.parametrize(("sections", "channel", "drive_kw"), [
    ({"safety": {"enabled": False}}, LOSSY, {}),
    ({"platoon": {"tau_range_s": [0.2, 0.9]}, "safety": {"brake_mps2": 4.0, "min_gap_m": 3.0}}, CV2X, {}),
    ({}, BERNOULLI, {"dtype": np.float32, "blackout_steps": (20, 45)}),
    ({"platoon": {"n_vehicles": 9, "init_gap_noise_m": 2.0}, "safety": {"enabled": False}}, LOSSY,
     {"scale_mps2": 6.0}),
], ids=["safety-off", "lag-range-cv2x", "bernoulli-float32-blackout", "nine-vehicles-hard-commands"])
def test_compiled_dynamics_safety_reward_and_record_are_bit_identical(sections, channel, drive_kw):
    """What the compiled step fuses besides the channel (safety filter, lag model with per-vehicle lags,
    simulator step, reward, step record, radar, blackout) across the recipe's switches: filter off,
    drawn lags and a stricter filter, float32 commands through the clip, unfiltered commands far past
    the limits (collisions and terminations) in a longer platoon."""
    n_envs = 4
    recipes = [env_recipe(k, channel, n_envs, 30.0 if channel is CV2X else 0.0, **sections) for k in ("numpy", "numba")]
    ref, fast = (drive(r, 3, 260, **drive_kw) for r in recipes)
    assert_bit_identical(ref, fast)
    records = [r.arrays for r in ref[1:]]
    cut = np.concatenate([a.safety_delta_mps2[:, 1:] for a in records]) if records[0].safety_delta_mps2 is not None \
        else None
    if "safety" in sections and not sections["safety"].get("enabled", True):
        assert cut is None
    else:
        assert (cut < 0).mean() > 0.01  # the filter did cut commands
    if drive_kw.get("scale_mps2"):
        assert any(r.terminated.any() for r in ref[1:])  # some platoons collided and restarted
    if "blackout_steps" in drive_kw:
        dark = [a.dropped[1][~np.eye(recipes[0].platoon.n_vehicles, dtype=bool)].all() for a in records]
        assert any(dark) and not all(dark)  # the odd env's broadcasts were lost in its window only


def eval_metrics(recipe) -> dict:
    traces = []
    run_episodes(recipe, make_controller(recipe), NullRecorder(), on_trace=traces.append)
    return run_metrics(traces, recipe.platoon.dt_s, recipe.eval.comfort_norm_mps2)


@pytest.mark.parametrize("extra", [[], ["channel.model=cv2x", "sim.background.per_km=75"]],
                         ids=["quickstart", "quickstart-cv2x"])
def test_eval_metrics_are_identical_under_both_kernels(extra):
    """The metrics an eval derives (metrics.json's numbers) do not depend on the kernel: the quickstart's
    channel and a C-V2X one, a classical controller, two leaders of 300 steps."""
    base = ["algo.name=path-cacc", f"eval.profiles=[{PROFILE},i80_0400_veh2441]", "eval.seeds=[0]", "eval.splits=[]",
            "leader.window_steps=300", *extra]
    ref = eval_metrics(load_recipe(ROOT / "recipes" / "quickstart.yaml", [*base, "sim.kernel=numpy"]))
    fast = eval_metrics(load_recipe(ROOT / "recipes" / "quickstart.yaml", [*base, "sim.kernel=numba"]))
    assert ref == fast
    assert ref["episodes"] == 2


def test_unknown_kernel_is_a_recipe_error():
    with pytest.raises(RecipeError, match="kernel"):
        env_recipe("cuda", CV2X, 1)


@pytest.fixture
def no_numba(monkeypatch):
    """numba as if uninstalled: a None entry in sys.modules makes `import numba` raise ImportError."""
    for name in [m for m in sys.modules if m == "numba" or m.startswith("numba.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "numba", None)
    monkeypatch.delitem(sys.modules, "dct.channel.numba_kernels", raising=False)


def test_without_numba_the_default_runs_the_numpy_reference(no_numba):
    assert resolve_kernel(None) == "numpy"
    env = VecPlatoonEnv(env_recipe(None, CV2X, 2))
    assert env.kernel == "numpy"
    assert type(env.mailbox) is Mailbox and env.channel._kernels is None
    env.close()


def test_without_numba_an_explicit_numba_kernel_is_one_clear_line(no_numba):
    with pytest.raises(KernelUnavailable) as err:
        VecPlatoonEnv(env_recipe("numba", CV2X, 1))
    message = str(err.value)
    assert isinstance(err.value, DctError) and err.value.exit_code == 2
    assert "\n" not in message and "numba" in message and "sim.kernel: numpy" in message


def test_with_numba_the_default_runs_numba():
    env = VecPlatoonEnv(env_recipe(None, CV2X, 1))
    assert env.kernel == "numba" and isinstance(env.mailbox, NumbaMailbox) and env.channel._kernels is not None
    env.close()


def test_the_yardsticks_cache_key_ignores_the_kernel():
    """An eval under either kernel computed the same numbers, so dct yardsticks reuses it under the other."""
    from dct.core.recipe import recipe_to_yaml
    from dct.loops.yardsticks import _key

    keys = {k: _key(recipe_to_yaml(env_recipe(k, CV2X, 1)), None) for k in ("numpy", "numba", None)}
    assert len(set(keys.values())) == 1
    assert _key(recipe_to_yaml(env_recipe("numpy", LOSSY, 1)), None) != keys["numpy"]  # the key does see the channel


SMALL = ["--set", "eval.profiles=[i80_0400_veh2139]", "--set", "eval.seeds=[0]", "--set", "leader.window_steps=60"]


def test_cli_without_numba_an_explicit_numba_is_one_line_and_writes_no_run(no_numba, runs_dir):
    from typer.testing import CliRunner

    from dct.cli.main import app

    res = CliRunner().invoke(app, ["eval", "recipes/demo/path-cacc.yaml", *SMALL, "--set", "sim.kernel=numba", "-q"])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: sim.kernel numba") and "Traceback" not in res.output
    assert not runs_dir.exists() or not any(runs_dir.iterdir())


def test_cli_without_numba_the_default_runs_and_says_it_is_slower(no_numba, runs_dir):
    from typer.testing import CliRunner

    from dct.cli.main import app

    res = CliRunner().invoke(app, ["eval", "recipes/demo/path-cacc.yaml", *SMALL])
    assert res.exit_code == 0, res.output
    assert res.output.count("numba is not installed") == 1 and "slower" in res.output


@pytest.mark.sumo
def test_sumo_driven_background_is_bit_identical_under_both_kernels(monkeypatch):
    """SUMO's background vehicles come and go (slots turn valid and invalid): the compiled SPS counts only
    the active ones and the platoon's reservations survive, as in the reference; the links and SPS of
    every step are one compiled call (numba_kernels.links_and_sps). A small resource pool (one subchannel
    of 10 subframes) makes background vehicles share the platoon's resources, so their rows count too."""
    pytest.importorskip("libsumo")
    from dct.channel.cv2x import Cv2xChannel

    rows, interferers = Cv2xChannel._background_rx_mw, []

    def spy(self, env, *args):  # the reference's background rows: the compiled run must match them
        interferers.append(env.size)
        return rows(self, env, *args)

    monkeypatch.setattr(Cv2xChannel, "_background_rx_mw", spy)

    def sumo_recipe(kernel):
        return recipe_from_dict({
            "name": "kernel", "algo": {"name": "acc"}, "channel": {"model": "cv2x",
                                                                  "cv2x": {"subchannels": 1, "interval_ms": 10}},
            "sim": {"backend": "sumo", "envs": 1, "kernel": kernel,
                    "background": {"per_km": 60, "lanes": 2, "in_sumo": True}},
            "leader": {"profiles": [PROFILE], "window_steps": 150},
        })

    ref = drive(sumo_recipe("numpy"), 3, 150)
    assert len(interferers) > 10  # on many steps a background vehicle shared a platoon sender's resource
    fast = drive(sumo_recipe("numba"), 3, 150)
    assert_bit_identical(ref, fast)


@pytest.mark.parametrize("n", [1, 5, 6, 7, 8, 9, 21, 64, 127, 128])
def test_compiled_row_means_are_numpys_mean_bit_for_bit(n):
    """cv2x_step takes the platoon's centre itself: numpy's pairwise order, not a plain running sum (which
    differs from np.mean in the last bit for 8 and more vehicles)."""
    from dct.channel.numba_kernels import row_means

    rng = np.random.default_rng(n)
    x = rng.uniform(0.0, 3000.0, (400, n)) * rng.choice([1e-6, 1.0, 1e6], (400, 1))
    x[0] = -0.0
    assert row_means(x).tobytes() == x.mean(axis=1).tobytes()
    if n >= 8:
        plain = np.array([sum(row.tolist()) / n for row in x])
        assert plain.tobytes() != x.mean(axis=1).tobytes()  # the order matters at this size


def test_a_boxed_stream_draws_the_generators_own_numbers():
    """The kernels draw through an RngBox: the Generator's stream goes on where the box left it, and the
    box follows the Generator it is asked for (compiled SPS against the reference on twin streams)."""
    from dct.channel.cv2x_sps import NumbaSps, Sps
    from dct.channel.numba_kernels import BoxedStream
    from dct.core.recipe import Cv2xConfig

    boxed = BoxedStream()
    rng, twin = np.random.default_rng(5), np.random.default_rng(5)
    assert boxed(rng) is boxed(rng) and boxed(twin) is not boxed(rng)
    cfg = Cv2xConfig()
    fast, ref = NumbaSps(cfg), Sps(cfg)
    active = np.ones((2, 40), dtype=bool)
    x, y = np.arange(80.0).reshape(2, 40), np.zeros((2, 40))
    for sps, stream in ((fast, rng), (ref, twin)):
        sps.reset(2, 40)
        sps.initial_allocation(active, x, y, stream)
    first = ref.resource.copy()
    for _ in range(30):  # counters run out and reservations move: draws in both streams
        fast.advance(active, x, y, rng)
        ref.advance(active, x, y, twin)
    assert fast.resource.tobytes() == ref.resource.tobytes() and fast.counter.tobytes() == ref.counter.tobytes()
    assert (ref.resource != first).any()  # some reservations moved
    assert rng.random(3).tobytes() == twin.random(3).tobytes()
