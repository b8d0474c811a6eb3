"""Loading a run's episodes from its log (the one path every analysis command takes)."""

from __future__ import annotations

from dct.analysis.episodes import EpisodeTrace, episodes_from_messages
from dct.errors import LogCorrupt
from dct.record.reader import read_run_logs
from dct.registry import Run


def load_traces(run: Run) -> tuple[list[EpisodeTrace], str | None]:
    """Every episode in the run's log segments, and a note when part of a log had to be recovered."""
    log = read_run_logs(run.dir)
    traces = episodes_from_messages(log.messages)
    if not traces:
        raise LogCorrupt(f"run {run.id}: its log holds no /platoon/state messages")
    return traces, log.recovered
