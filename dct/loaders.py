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


def run_recipe(run: Run):
    """The run's resolved recipe, or None when it cannot be read (analysis then infers dt from the log)."""
    from dct.errors import DctError
    from dct.recipe import load_recipe

    try:
        return load_recipe(run.dir / "resolved.yaml")
    except DctError:
        return None


def traces_metrics(run: Run, traces: list[EpisodeTrace]) -> dict:
    """run_metrics of some of a run's traces with the run's own dt and comfort norm (as metrics.json)."""
    from dct.analysis.metrics import A_NORM_MPS2, run_metrics

    recipe = run_recipe(run)
    if recipe is None:
        return run_metrics(traces, None, A_NORM_MPS2)
    return run_metrics(traces, recipe.platoon.dt_s, recipe.eval.comfort_norm_mps2)


def run_label(run: Run) -> str:
    """Short, still unique label of a run in tables and figures: recipe name and the id's random suffix."""
    return f"{run.info.get('recipe', '?')}·{run.id[-6:]}"
