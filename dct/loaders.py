"""Loading a run's episodes from its log segments (the one path every analysis command takes)."""

from __future__ import annotations

from collections.abc import Sequence

from dct.analysis.episodes import EpisodeTrace, episodes_from_run
from dct.errors import LogCorrupt
from dct.record.reader import log_segments
from dct.registry import Run

ADJACENCY = ("/comm/adjacency",)


def load_traces(run: Run, topics: Sequence[str] = ADJACENCY) -> tuple[list[EpisodeTrace], str | None]:
    """Every episode in the run's logs (streamed; only `topics` beside the state are decoded), and a
    note when a segment is unfinished and was read up to its last complete chunk."""
    traces = episodes_from_run(run.dir, topics)
    if not traces:
        raise LogCorrupt(f"run {run.id}: its log holds no /platoon/state messages")
    unfinished = [p.name for p in log_segments(run.dir) if p.name.endswith(".partial")]
    note = f"{', '.join(unfinished)} unfinished: read up to its last complete chunk" if unfinished else None
    return traces, note
