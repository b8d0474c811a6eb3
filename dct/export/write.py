"""Column batches -> parquet (pyarrow) or csv (standard library) files, streamed one batch at a time."""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from dct.analysis.episodes import EpisodeTrace
from dct.core.errors import DctError
from dct.export.tables import episode_columns, step_columns

FORMATS = ("parquet", "csv")


class ExportError(DctError):
    """An export cannot be written as asked (unknown format, missing optional package)."""

    exit_code = 2


class _CsvSink:
    """csv.writer rows; NaN as an empty cell (pandas.read_csv reads it back as NaN), floats via repr."""

    def __init__(self, path: Path, names: list[str]):
        self._fh = open(path, "w", newline="")  # noqa: SIM115 - closed by close()
        self._out = csv.writer(self._fh)
        self._out.writerow(names)

    @staticmethod
    def _cells(col: np.ndarray) -> list[str]:
        if col.dtype.kind == "f":
            return ["" if v != v else repr(v) for v in col.tolist()]
        return [str(v) for v in col.tolist()]

    def write(self, cols: dict[str, np.ndarray]) -> None:
        self._out.writerows(zip(*(self._cells(c) for c in cols.values()), strict=True))

    def close(self) -> None:
        self._fh.close()


class _ParquetSink:
    """One parquet file (zstd), one row group per batch, schema fixed by the first batch."""

    def __init__(self, path: Path, first: dict[str, np.ndarray]):
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:  # the parquet extra: its pyarrow matches the libarrow libsumo bundles
            raise ExportError("--format parquet needs pyarrow: pip install 'dct[parquet]' (csv needs nothing)") from None
        self._pa = pa
        self._schema = pa.table(first).schema
        self._writer = pq.ParquetWriter(path, self._schema, compression="zstd")

    def write(self, cols: dict[str, np.ndarray]) -> None:
        self._writer.write_table(self._pa.table(cols, schema=self._schema))

    def close(self) -> None:
        self._writer.close()


def write_table(batches: Iterable[dict[str, np.ndarray]], path: str | Path, fmt: str) -> int:
    """Write column batches (the same columns each) as one table; returns the number of rows."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}: choose one of {', '.join(FORMATS)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sink, names, rows = None, None, 0
    try:
        for cols in batches:
            if sink is None:
                names = list(cols)
                sink = _CsvSink(path, names) if fmt == "csv" else _ParquetSink(path, cols)
            elif list(cols) != names:
                raise ExportError(f"{path.name}: episodes with different columns (vehicles) cannot share one table")
            sink.write(cols)
            rows += len(next(iter(cols.values()), ()))
    finally:
        if sink is not None:
            sink.close()
    if sink is None:
        raise ExportError(f"nothing to write into {path.name}")
    return rows


def export_tables(
    traces: Sequence[EpisodeTrace], per_episode: list[dict], out_dir: str | Path, fmt: str,
    progress: Callable[[int], None] | None = None, *, run_id: str = "", method: str = "",
) -> dict[str, tuple[Path, int]]:
    """steps.<fmt> (one row per env/episode/step/vehicle) and episodes.<fmt> (one row per episode and CAV)
    in out_dir, both led by run_id, method (registry name) and split; returns name -> (path, rows).
    `progress(n)` is told the steps of each episode written."""
    out_dir = Path(out_dir)
    split_of = {(ep["env"], ep["episode"]): ep.get("split") or "" for ep in per_episode}

    def step_batches():
        for tr in traces:
            yield step_columns(tr, run_id, method, split_of.get((tr.env, tr.episode), ""))
            if progress:
                progress(tr.n_steps)

    steps = out_dir / f"steps.{fmt}"
    episodes = out_dir / f"episodes.{fmt}"
    return {
        "steps": (steps, write_table(step_batches(), steps, fmt)),
        "episodes": (episodes, write_table([episode_columns(per_episode, run_id, method)], episodes, fmt)),
    }
