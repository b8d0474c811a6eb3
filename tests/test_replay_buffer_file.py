"""buffer.npz: a stopped training's transitions saved beside its run and restored into a fresh learner."""

import numpy as np
import pytest

from dct.agents.learner import make_learner
from dct.core.errors import DctError
from dct.core.recipe import load_recipe
from dct.record.replay_buffer import BUFFER_FILE, drop_buffer, load_buffer, save_buffer

SMALL = ["train.buffer_size=50", "sim.envs=4"]


def _learner(algo: str = "dct-marl"):
    return make_learner(load_recipe(f"recipes/paper/{algo}.yaml", SMALL), 4)


def _fill(learner, rows: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(rows // 4):
        learner.buffer.add(**{k: rng.random((4, *v.shape[1:])) > 0.5 if v.dtype == bool
                              else rng.standard_normal((4, *v.shape[1:])).astype(v.dtype)
                              for k, v in learner.buffer.data.items()})  # fmt: skip


@pytest.mark.parametrize("rows", [12, 60])  # part of the ring, and a ring that wrapped (cursor != size)
def test_a_saved_buffer_comes_back_row_for_row_where_it_left_off(tmp_path, rows):
    before = _learner()
    _fill(before, rows)
    save_buffer(tmp_path, before.buffer, env_steps=1234)
    after = _learner()
    assert load_buffer(tmp_path, after.buffer, env_steps=1234) == (min(rows, 50), None)
    assert (after.buffer.cursor, after.buffer.size) == (before.buffer.cursor, before.buffer.size)
    for name, arr in before.buffer.data.items():
        np.testing.assert_array_equal(after.buffer.data[name], arr)
    # the next transitions land where the uninterrupted buffer would have put them
    _fill(before, 4, seed=1)
    _fill(after, 4, seed=1)
    assert all(np.array_equal(after.buffer.data[k], v) for k, v in before.buffer.data.items())


def test_a_stale_missing_or_foreign_buffer_restores_nothing(tmp_path):
    source = _learner()
    _fill(source, 20)
    assert load_buffer(tmp_path, source.buffer, 100)[0] == 0  # no file yet
    save_buffer(tmp_path, source.buffer, env_steps=100)
    fresh = _learner()
    rows, why = load_buffer(tmp_path, fresh.buffer, env_steps=200)  # a later checkpoint: not its buffer
    assert rows == 0 and "step 100" in why and len(fresh.buffer) == 0
    other = _learner("leb-marl")  # other observation sizes
    rows, why = load_buffer(tmp_path, other.buffer, env_steps=100)
    assert rows == 0 and "does not fit" in why and len(other.buffer) == 0 and not other.buffer.data["own"].any()
    for broken in ({"env_steps": np.arange(2)}, {"env_steps": np.asarray(100), "own": np.zeros(3)}):
        np.savez(tmp_path / BUFFER_FILE, **broken)  # a step that is no scalar; a ring with no position
        rows, why = load_buffer(tmp_path, fresh.buffer, env_steps=100)
        assert rows == 0 and why.startswith("buffer.npz ") and len(fresh.buffer) == 0
    (tmp_path / BUFFER_FILE).write_bytes(b"not a zip")
    rows, why = load_buffer(tmp_path, fresh.buffer, env_steps=100)
    assert rows == 0 and why.startswith("buffer.npz unreadable")
    (tmp_path / f".{BUFFER_FILE}.12345.tmp").write_bytes(b"a killed write")
    drop_buffer(tmp_path)
    assert not (tmp_path / BUFFER_FILE).exists()
    assert not list(tmp_path.glob(".*tmp"))  # nothing half-written left behind


def test_restore_refuses_a_ring_that_does_not_fit():
    learner = _learner()
    _fill(learner, 8)
    snap = {k: v.copy() for k, v in learner.buffer.snapshot().items()}
    snap["size"] = np.asarray(99)
    with pytest.raises(DctError, match="do not fit"):
        _learner().buffer.restore(snap)
