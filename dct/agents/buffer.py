"""Replay buffer over stacked arrays: one row per env-step transition, all agents of a platoon together."""

from __future__ import annotations

import numpy as np

from dct.errors import DctError


class ReplayBuffer:
    """A ring of `capacity` transitions; every field is one preallocated array (capacity, *shape).

    `add` takes a batch of E transitions (one per env of the vector env) per field; `sample` draws rows
    uniformly with replacement from what has been written.
    """

    def __init__(self, capacity: int, fields: dict[str, tuple[tuple[int, ...], np.dtype]], rng: np.random.Generator):
        if capacity < 1:
            raise DctError("replay buffer capacity must be >= 1")
        self.capacity, self.rng = capacity, rng
        self.data = {name: np.zeros((capacity, *shape), dtype=dtype) for name, (shape, dtype) in fields.items()}
        self.cursor = 0  # next row to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, **batch: np.ndarray) -> None:
        if set(batch) != set(self.data):
            raise DctError(f"replay buffer: expected fields {sorted(self.data)}, got {sorted(batch)}")
        n = len(next(iter(batch.values())))
        rows = (self.cursor + np.arange(n)) % self.capacity
        for name, value in batch.items():
            self.data[name][rows] = value
        self.cursor = int((self.cursor + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        if self.size == 0:
            raise DctError("replay buffer is empty")
        rows = self.rng.integers(0, self.size, size=batch_size)
        return {name: arr[rows] for name, arr in self.data.items()}

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.data.values())
