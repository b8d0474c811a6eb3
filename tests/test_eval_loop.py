"""The eval loop's per-step helpers: traces of finished episodes, the active mask, the divergence check."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from dct.core.errors import PhysicsDiverged
from dct.core.step_arrays import StepArrays, first_nonfinite, raise_if_diverged, with_active
from dct.loops.env import EpisodeSpec
from dct.loops.evaluate import EpisodeAccumulator
from tests.helpers import constant_leader

pytestmark = pytest.mark.filterwarnings("error")  # an overflow warning of the fast finite check fails

E, N = 3, 4


def _arrays(rng, episode: np.ndarray, step: np.ndarray, safety: bool = True) -> StepArrays:
    f = lambda *shape: rng.normal(size=(E, *shape))  # noqa: E731
    return StepArrays(
        episode=episode.copy(), step=step.copy(), t_s=step * 0.1, position_m=f(N), speed_mps=f(N), accel_mps2=f(N),
        command_mps2=f(N), gap_m=f(N), spacing_error_m=f(N), speed_error_mps=f(N), reward=f(N),
        collided=rng.random(E) < 0.1, delay_ms=f(N, N), dropped=rng.random((E, N, N)) < 0.5,
        adjacency=(rng.random((E, N, N)) < 0.5).astype(np.int8), safety_delta_mps2=f(N) if safety else None,
    )


def _reference_trace(steps: deque, e: int, name: str) -> np.ndarray:
    """The rows of env e's current episode, filtered row by row (what a trace must hold)."""
    rows = [s for s in steps if s.episode[e] == steps[-1].episode[e]]
    return np.stack([getattr(s, name)[e] for s in rows])


@pytest.mark.parametrize("safety", [True, False])
def test_traces_hold_each_env_current_episode_when_envs_began_at_different_steps(safety):
    rng, acc = np.random.default_rng(0), EpisodeAccumulator()
    episode, step = np.arange(E), np.zeros(E, dtype=np.int64)
    for t in range(30):
        step += 1
        if t in (7, 19):  # env 1 restarts twice, env 2 once: three different starts
            episode[1], step[1] = episode[1] + E, 1
        if t == 12:
            episode[2], step[2] = episode[2] + E, 1
        acc.add(_arrays(rng, episode, step, safety))
    specs = {e: EpisodeSpec(constant_leader(10.0 + e), 0, seed=e) for e in range(E)}
    traces = acc.traces([2, 0, 1], specs)
    assert sorted(traces) == [0, 1, 2]
    lengths = {e: len(traces[e].t_s) for e in traces}
    assert lengths == {0: 30, 1: 11, 2: 18}  # restarts at t = 19 and t = 12
    for e, trace in traces.items():
        assert trace.env == e and trace.episode == episode[e] and trace.seed == e
        assert trace.profile == specs[e].profile.name
        for name in ("step", "t_s", "position_m", "speed_mps", "reward", "collided", "delay_ms", "dropped", "adjacency"):
            np.testing.assert_array_equal(getattr(trace, name), _reference_trace(acc.steps, e, name), err_msg=name)
        if safety:
            np.testing.assert_array_equal(trace.safety_delta_mps2, _reference_trace(acc.steps, e, "safety_delta_mps2"))
        else:
            assert trace.safety_delta_mps2 is None
        assert trace.adjacency_logged.shape == (lengths[e],) and trace.adjacency_logged.all()
        np.testing.assert_array_equal(acc.trace(e, specs[e]).position_m, trace.position_m)


def test_with_active_replaces_only_the_mask():
    arrays = _arrays(np.random.default_rng(1), np.arange(E), np.ones(E, dtype=np.int64))
    mask = np.array([True, False, True])
    new = with_active(arrays, mask)
    assert new.active is mask and arrays.active is None
    assert new.position_m is arrays.position_m and new.safety_delta_mps2 is arrays.safety_delta_mps2
    assert new == StepArrays(**{**arrays.__dict__, "active": mask})


def test_the_divergence_check_finds_a_nan_and_passes_huge_finite_states():
    arrays = _arrays(np.random.default_rng(2), np.arange(E), np.ones(E, dtype=np.int64))
    huge = np.full((E, N), 1e308)  # their sum overflows: the exact search must clear them
    assert first_nonfinite(with_active(arrays, None)) is None
    raise_if_diverged(StepArrays(**{**arrays.__dict__, "speed_mps": huge}))
    bad = arrays.accel_mps2.copy()
    bad[1, 2] = np.inf
    where = first_nonfinite(StepArrays(**{**arrays.__dict__, "accel_mps2": bad}))
    assert where == "env 1 episode 1 step 1: vehicle 2 accel_mps2 = inf"
    with pytest.raises(PhysicsDiverged):
        raise_if_diverged(StepArrays(**{**arrays.__dict__, "accel_mps2": bad}))
