"""What the sweep's parent process tells a progress display (the CLI renders it with rich)."""

from __future__ import annotations

from typing import Protocol


class SweepDisplay(Protocol):
    def job_started(self, job_id: str, label: str, total: int) -> None: ...

    def job_placed(self, job_id: str, node: str) -> None: ...

    def job_advanced(self, job_id: str, n: int, info: str | None) -> None: ...

    def job_finished(self, job_id: str, status: str) -> None: ...


class NullDisplay:
    """No display (`dct sweep -q`, library callers)."""

    def job_started(self, job_id: str, label: str, total: int) -> None:
        pass

    def job_placed(self, job_id: str, node: str) -> None:
        pass

    def job_advanced(self, job_id: str, n: int, info: str | None) -> None:
        pass

    def job_finished(self, job_id: str, status: str) -> None:
        pass
