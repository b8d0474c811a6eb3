"""What a report says of a resumed training: run.json `resumes`, or for older runs their log segments."""

from pathlib import Path

from dct.analysis.loaders import describe_resumes, resume_history


class _Run:
    def __init__(self, info: dict, segments: int):
        self.info, self._segments = info, segments

    def log_segments(self) -> list[Path]:
        return [Path(f"log-{k:03d}.mcap") for k in range(self._segments)]


def test_a_run_resumed_before_dct_kept_buffers_reads_from_its_segments():
    old = _Run({"resumed_from_step": 840_800}, segments=3)  # resumed twice, only the last step recorded
    history = resume_history(old)
    assert [r["from_step"] for r in history] == [None, 840_800] and all(r["buffer_rows"] == 0 for r in history)
    assert describe_resumes(history) == (", resumed 2× (from an earlier step, empty replay buffer; "
                                         "from 840,800 env steps, empty replay buffer)")
    assert resume_history(_Run({}, segments=1)) == [] and describe_resumes([]) == ""


def test_a_run_with_resume_records_is_read_as_recorded():
    records = [{"from_step": 400_000, "buffer_rows": 200_000}, {"from_step": 700_000, "buffer_rows": 0, "why_empty": "x"}]
    run = _Run({"resumes": records, "resumed_from_step": 700_000}, segments=3)
    assert resume_history(run) == records
    assert describe_resumes(records) == (", resumed 2× (from 400,000 env steps with 200,000 buffered transitions; "
                                         "from 700,000 env steps, empty replay buffer)")
