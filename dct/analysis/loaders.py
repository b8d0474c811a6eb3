"""Loading a run's episodes from its log segments (the one path every analysis command takes)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import orjson

from dct.analysis.episodes import EpisodeTrace, episodes_from_run
from dct.core.errors import LogCorrupt
from dct.record.reader import SegmentHealth
from dct.registry import Run

ADJACENCY = ("/comm/adjacency",)


@dataclass(frozen=True)
class LogDamage:
    """What an analysis of a damaged or unfinished log lost: bytes past the last readable record and
    the unfinished episodes (fragments) left out, or counted when asked."""

    run_id: str
    segments: tuple[SegmentHealth, ...]  # the damaged or unfinished ones
    fragments: int  # episodes with no end in the log
    fragments_included: bool

    @property
    def bytes_unread(self) -> int:
        return sum(s.bytes_unread for s in self.segments)

    def __str__(self) -> str:
        names = ", ".join(s.name for s in self.segments)
        total = sum(s.bytes_total for s in self.segments)
        kept = "counted (--include-partial)" if self.fragments_included else "left out (--include-partial counts them)"
        return (f"run {self.run_id}: {names} damaged or unfinished: {self.bytes_unread:,} of {total:,} bytes "
                f"unreadable; {self.fragments} unfinished episode(s) {kept}")

    def as_dict(self) -> dict:
        """The record metrics.json keeps of it."""
        return {
            "segments": [{"name": s.name, "bytes_total": s.bytes_total, "bytes_unread": s.bytes_unread,
                          "note": s.note} for s in self.segments],
            "bytes_unread": self.bytes_unread,
            "fragments": self.fragments,
            "fragments_included": self.fragments_included,
        }


def load_traces(
    run: Run, topics: Sequence[str] = ADJACENCY, include_partial: bool = False
) -> tuple[list[EpisodeTrace], LogDamage | None]:
    """Every episode in the run's logs (streamed; only `topics` beside the state are decoded), and what
    was lost when a segment is damaged or unfinished (None: every segment is whole). From such a log
    the episodes it holds no end of are left out unless `include_partial`."""
    health: list[SegmentHealth] = []
    traces = episodes_from_run(run.dir, topics, health)
    if not traces:
        raise LogCorrupt(f"run {run.id}: its log holds no /platoon/state messages")
    # a .partial segment never got its finishing rename, even where every byte reads (a done run's
    # log.mcap.partial): its numbers are said to come from an unfinished log, never shown as whole
    damaged = tuple(h for h in health if not h.complete or h.name.endswith(".partial"))
    if not damaged:
        return traces, None
    fragments = sum(not t.finished for t in traces)
    damage = LogDamage(run.id, damaged, fragments, include_partial)
    if not include_partial:
        traces = [t for t in traces if t.finished]
        if not traces:
            raise LogCorrupt(f"{damage}; no finished episode is left to analyse")
    return traces, damage


def run_recipe(run: Run):
    """The run's resolved recipe, or None when it cannot be read (analysis then infers dt from the log)."""
    from dct.core.errors import DctError
    from dct.core.recipe import load_recipe

    try:
        return load_recipe(run.dir / "resolved.yaml")
    except DctError:
        return None


def run_method(run: Run) -> str:
    """The registry name of the run's method (algo.name of its resolved recipe); "" when unreadable."""
    recipe = run_recipe(run)
    return "" if recipe is None else recipe.algo.name


def traces_metrics(run: Run, traces: list[EpisodeTrace]) -> dict:
    """run_metrics of some of a run's traces with the run's own dt and comfort norm (as metrics.json)."""
    from dct.analysis.metrics import A_NORM_MPS2, run_metrics

    recipe = run_recipe(run)
    if recipe is None:
        return run_metrics(traces, None, A_NORM_MPS2)
    return run_metrics(traces, recipe.platoon.dt_s, recipe.eval.comfort_norm_mps2)


def train_summaries(run: Run) -> list[dict]:
    """The /train/episode summaries of every log segment of a training run."""
    from dct.record.reader import iter_messages

    out = []
    for seg in run.log_segments():
        out.extend(msg for _, _, msg in iter_messages(seg, ["/train/episode"]))
    return out


def run_label(run: Run) -> str:
    """A run's label where it must be unique on its own (a per-run appendix, a figure title): its method
    and salient settings (dct.analysis.run_names.run_title) and the id's random suffix."""
    from dct.analysis.run_names import run_title

    return f"{run_title(run)}·{run.id[-6:]}"


def read_metrics(run: Run, required: bool = True) -> dict | None:
    """The run's metrics.json (derived from its log), or None when absent and not required."""
    path = run.dir / "metrics.json"
    if not path.is_file():
        if required:
            raise LogCorrupt(f"run {run.id} has no metrics.json (was it finished?)")
        return None
    try:
        metrics = orjson.loads(path.read_bytes())
    except orjson.JSONDecodeError as exc:
        raise LogCorrupt(f"run {run.id}: metrics.json is damaged ({exc.msg} at byte {exc.pos})") from None
    if not isinstance(metrics, dict) or not isinstance(metrics.get("metrics", {}), dict):
        raise LogCorrupt(f"run {run.id}: metrics.json is not a metrics record")
    return metrics


def resume_history(run: Run) -> list[dict]:
    """Every resume of a training run, oldest first: {from_step, buffer_rows[, why_empty]}. A run resumed
    before run.json kept `resumes` shows one record per later log segment, with the empty buffer every
    resume had then and the start step only of the last (run.json `resumed_from_step`)."""
    if "resumes" in run.info:
        return list(run.info["resumes"])
    older = [{"from_step": None, "buffer_rows": 0, "why_empty": "dct did not keep replay buffers yet"}
             for _ in run.log_segments()[1:]]  # fmt: skip
    if older:
        older[-1]["from_step"] = run.info.get("resumed_from_step")
    return older


def describe_resumes(resumes: Sequence[dict]) -> str:
    """', resumed 2x (from 400,000 env steps with 200,000 buffered transitions; from ...)', or ''."""
    if not resumes:
        return ""

    def one(r: dict) -> str:
        at = f"from {r['from_step']:,} env steps" if isinstance(r.get("from_step"), int) else "from an earlier step"
        rows = int(r.get("buffer_rows") or 0)
        return f"{at} with {rows:,} buffered transitions" if rows else f"{at}, empty replay buffer"

    return f", resumed {len(resumes)}× ({'; '.join(one(r) for r in resumes)})"
