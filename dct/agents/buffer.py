"""Replay buffer over stacked arrays: one row per env-step transition, all agents of a platoon together."""

from __future__ import annotations

import numpy as np

from dct.core.errors import DctError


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

    def snapshot(self) -> dict[str, np.ndarray]:
        """What is written, by field (views of the first `size` rows: the whole ring once it wrapped),
        with the write position: what `restore` needs to continue exactly here."""
        return {**{name: arr[: self.size] for name, arr in self.data.items()},
                "cursor": np.asarray(self.cursor), "size": np.asarray(self.size)}  # fmt: skip

    def restore(self, snapshot: dict[str, np.ndarray]) -> None:
        """The inverse of snapshot; one of other fields, shapes or a larger size than fits is a DctError
        and leaves the buffer as it was."""
        if not {"size", "cursor"} <= set(snapshot) or snapshot["size"].shape != () or snapshot["cursor"].shape != ():
            raise DctError("replay snapshot: no ring position (size, cursor) in it")
        size, cursor = int(snapshot["size"]), int(snapshot["cursor"])
        if set(snapshot) - {"cursor", "size"} != set(self.data):
            raise DctError(f"replay snapshot: fields {sorted(set(snapshot) - {'cursor', 'size'})}, "
                           f"this buffer has {sorted(self.data)}")  # fmt: skip
        if not 0 <= size <= self.capacity or not 0 <= cursor < self.capacity or (size < self.capacity and cursor != size):
            raise DctError(f"replay snapshot: {size:,} rows (cursor {cursor:,}) do not fit a ring of {self.capacity:,}")
        for name, arr in self.data.items():
            saved = snapshot[name]
            if saved.shape != (size, *arr.shape[1:]) or saved.dtype != arr.dtype:
                raise DctError(f"replay snapshot: field {name} is {saved.dtype}{list(saved.shape)}, "
                               f"expected {arr.dtype}{[size, *arr.shape[1:]]}")  # fmt: skip
        for name, arr in self.data.items():
            arr[:size] = snapshot[name]
        self.cursor, self.size = cursor, size

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.data.values())
