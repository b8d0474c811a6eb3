"""train.blackout: a seeded share of training episodes loses every V2V packet for a window (issue 31, 2c)."""

import math

import numpy as np
import pytest
import torch

import dct.loops.train as train_module
from dct.core.recipe import BlackoutMixConfig, load_recipe
from dct.loops.env import VecPlatoonEnv
from dct.loops.train import blackout_window, train
from dct.record.checkpoint import load_checkpoint
from dct.record.reader import read_run_logs
from dct.registry import list_runs
from tests.helpers import refused

QUICKSTART = "recipes/quickstart.yaml"
BLACKOUT_RECIPE = "recipes/blackout/quickstart-dct-blackout.yaml"
# 2 platoons of 50-step (5 s) episodes: 300 env steps are 3 episodes each
TINY = ["sim.envs=2", "leader.window_steps=50", "leader.synthetic.count=2", "algo.hidden=16",
        "train.total_steps=300", "record.checkpoint_every_steps=100", "train.batch_size=32"]
LEARNING = [*TINY, "train.warmup_steps=200"]  # the last 100 env steps update the nets
WARM_UP_ONLY = [*TINY, "train.warmup_steps=300"]  # random actions throughout: quick, and drops comparable
WINDOW = "train.blackout={fraction: %s, onset_s: [1.0, 2.0], duration_s: [1.0, 1.5]}"


def _train(runs_dir, overrides):
    return train(load_recipe(QUICKSTART, overrides), runs_dir)


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _same_leaf(a, b) -> bool:
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    return a == b


def _episodes(log, topic):
    """{(env, episode): {step: message}} of a per-step topic."""
    out: dict = {}
    for m in log.topic(topic):
        out.setdefault((m["env"], m["episode"]), {})[m["step"]] = m
    return out


def _all_dropped(msg) -> bool:
    """Every off-diagonal packet of the broadcast behind this step was lost."""
    rows = [r["dropped"] for r in msg["rows"]]
    return all(rows[i][j] for i in range(len(rows)) for j in range(len(rows)) if i != j)


def _off_diagonal(msg) -> list[float]:
    rows = [r["delay_ms"] for r in msg["rows"]]
    return [rows[i][j] for i in range(len(rows)) for j in range(len(rows)) if i != j]


def _without_wall_clock(messages: list[dict]) -> list[dict]:
    """The messages less their wall-clock rate (/train/update's env_steps_per_s), the one field two runs of
    the same training cannot share."""
    return [{k: v for k, v in m.items() if k != "env_steps_per_s"} for m in messages]


def test_fraction_zero_reproduces_the_training_without_the_mix(runs_dir, monkeypatch, one_torch_thread):
    """Field absent on the code path without the mix (no window drawn, the channel as it comes) against
    fraction 0 with its ranges set: the same states, drops, episodes and checkpoint tensors, bit for bit."""
    with monkeypatch.context() as m:
        m.setattr(VecPlatoonEnv, "_black_out", lambda self, tx: tx)
        m.setattr(train_module, "blackout_window", lambda *a, **k: None)
        before = _train(runs_dir / "before", LEARNING)
    after = _train(runs_dir / "after", [*LEARNING, WINDOW % 0.0])
    logs = [read_run_logs(r.dir) for r in (before, after)]
    for topic in ("/platoon/state", "/comm/drop", "/comm/delay", "/train/episode", "/train/update"):
        assert _without_wall_clock(logs[0].topic(topic)) == _without_wall_clock(logs[1].topic(topic)), topic
    assert logs[0].topic("/train/update"), "the short training must include updates"
    (step0, ckpt0), (step1, ckpt1) = load_checkpoint(before), load_checkpoint(after)
    assert step0 == step1 == 300
    leaves0, leaves1 = dict(_leaves(ckpt0["learner"])), dict(_leaves(ckpt1["learner"]))
    assert leaves0.keys() == leaves1.keys()
    assert any(isinstance(v, torch.Tensor) for v in leaves0.values())
    assert all(_same_leaf(leaves0[k], leaves1[k]) for k in leaves0), [
        k for k in leaves0 if not _same_leaf(leaves0[k], leaves1[k])]


def test_fraction_one_darkens_a_window_of_every_episode_and_nothing_else(runs_dir, one_torch_thread):
    dark_run = _train(runs_dir / "dark", [*WARM_UP_ONLY, WINDOW % 1.0])
    radio_run = _train(runs_dir / "radio", [*WARM_UP_ONLY, WINDOW % 0.0])
    dark, radio = read_run_logs(dark_run.dir), read_run_logs(radio_run.dir)
    dark_drop, radio_drop = _episodes(dark, "/comm/drop"), _episodes(radio, "/comm/drop")
    dark_delay, radio_delay = _episodes(dark, "/comm/delay"), _episodes(radio, "/comm/delay")
    assert dark_drop.keys() == radio_drop.keys() and len(dark_drop) == 6  # 2 envs x 3 episodes
    max_age_ms = load_recipe(QUICKSTART).channel.max_age_ms
    windows = set()
    for key, steps in dark_drop.items():
        # step s logs the drops of the broadcast of step s-1: the window [first, end) shows at first+1 ..
        dark_steps = [s for s in sorted(steps) if _all_dropped(steps[s])]
        first, last = dark_steps[0] - 1, dark_steps[-1] - 1
        assert dark_steps == list(range(first + 1, last + 2)), (key, dark_steps)  # one window, unbroken
        assert 10 <= first <= 20 and 10 <= last - first + 1 <= 15, (key, first, last)  # onset 1-2 s, 1-1.5 s
        windows.add((first, last))
        # outside the window the channel's draws are those of the run without the mix
        for s in steps:
            if s not in dark_steps:
                assert steps[s]["rows"] == radio_drop[key][s]["rows"], (key, s)
        # the mailbox holds stale samples (at least a step old once the window starts), then ages them out:
        # past max_age_ms into the window none is available (-1 in the log), where the radio-on run has some
        held = _off_diagonal(dark_delay[key][first + 1])
        assert all(v == -1.0 or v >= 100.0 for v in held), held
        aged_step = first + 1 + math.ceil(max_age_ms / 100.0)
        assert all(v == -1.0 for v in _off_diagonal(dark_delay[key][aged_step])), key
        assert any(v >= 0.0 for v in _off_diagonal(radio_delay[key][aged_step])), key
    assert len(windows) > 1  # drawn per episode, not one window for all
    # the leader draws (which profile, from where) are those of the run without the mix
    leader = lambda log: [(m["env"], m["episode"], m["speed_mps"][0]) for m in log.topic("/platoon/state")]  # noqa: E731
    assert leader(dark) == leader(radio)


def test_window_draws():
    rng = np.random.default_rng(1)
    state = rng.bit_generator.state
    assert blackout_window(BlackoutMixConfig(fraction=0.0, onset_s=(1.0, 2.0)), 50, 0.1, rng) is None
    assert rng.bit_generator.state == state  # fraction 0 draws nothing
    rest = BlackoutMixConfig(fraction=1.0, onset_s=(3.0, 3.0), duration_s=None)
    assert blackout_window(rest, 50, 0.1, rng) == (30, 51)  # to the end, the final broadcast included
    cut = BlackoutMixConfig(fraction=1.0, onset_s=(4.0, 4.0), duration_s=(100.0, 100.0))
    assert blackout_window(cut, 50, 0.1, rng) == (40, 51)
    some = BlackoutMixConfig(fraction=0.25, onset_s=(0.0, 4.0), duration_s=(0.5, 1.0))
    drawn = [blackout_window(some, 50, 0.1, rng) for _ in range(4000)]
    share = sum(w is not None for w in drawn) / len(drawn)
    assert 0.22 < share < 0.28
    assert all(0 <= a <= 40 and 5 <= b - a <= 10 for a, b in (w for w in drawn if w is not None))


@pytest.mark.parametrize(("setting", "match"), [
    ("train.blackout.fraction=1.5", "train.blackout.fraction"),
    ("train.blackout.fraction=-0.1", "train.blackout.fraction"),
    ("train.blackout.onset_s=[10.0, 60.0]", "train.blackout.onset_s: high (60.0 s) is not inside the episode"),
    ("train.blackout.duration_s=[-1.0, 2.0]", "train.blackout.duration_s"),
    ("train.blackout.duration_s=[3.0, 2.0]", "duration_s is a range [low, high] with low <= high"),
])
def test_bad_blackout_refused_with_one_line(runs_dir, setting, match):
    refused("recipe", "check", BLACKOUT_RECIPE, "--set", setting, match=match)
    refused("train", BLACKOUT_RECIPE, "--set", setting, "--max-steps", "10", "-q", match=match)
    assert not runs_dir.exists() or not list_runs(runs_dir)  # nothing written


def test_the_onset_is_a_training_check_not_a_schema_rule(runs_dir):
    """A recipe whose onsets reach past a short window loads and evaluates (evaluation draws no windows);
    only training it is refused, by the library as by the CLI, before anything is written."""
    from dct.core.errors import RecipeError
    from dct.loops.validate import check_recipe, check_training

    short = load_recipe(BLACKOUT_RECIPE, ["leader.window_steps=50"])  # 5 s episodes, onsets 5-50 s
    check_recipe(short)
    with pytest.raises(RecipeError, match=r"train.blackout.onset_s: high \(50.0 s\) is not inside the episode"):
        check_training(short)
    with pytest.raises(RecipeError, match="train.blackout.onset_s"):
        train(short, runs_dir)
    assert not runs_dir.exists() or not list_runs(runs_dir)
    check_training(load_recipe(BLACKOUT_RECIPE, ["leader.window_steps=50", "train.blackout.fraction=0"]))
    check_training(load_recipe(BLACKOUT_RECIPE))  # 60 s episodes hold onsets up to 50 s


def test_shipped_blackout_recipe_is_quickstart_dct_with_the_mix():
    mix = load_recipe(BLACKOUT_RECIPE)
    assert mix.platoon.radar and mix.train.blackout.fraction == 0.3
    plain = load_recipe("recipes/quickstart-dct.yaml", [f"name={mix.name}"])
    assert mix.model_dump(exclude={"train": {"blackout"}}) == plain.model_dump(exclude={"train": {"blackout"}})
