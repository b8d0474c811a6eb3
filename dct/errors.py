"""Errors the library raises; the CLI turns them into one-line messages and exit codes."""


class DctError(Exception):
    """Base of every error dct raises on purpose. `exit_code` is what the CLI exits with."""

    exit_code = 1


class RecipeError(DctError):
    """A recipe (or an override) is invalid: the message names the field path and the reason."""

    exit_code = 2


class RunNotFound(DctError):
    """No run matches the given id or prefix, or the id is not a plain run name."""

    exit_code = 2


class AmbiguousRunId(RunNotFound):
    """A prefix matches several runs; the message lists them."""


class SimCrashed(DctError):
    """The simulator failed; carries the command line and seed needed to reproduce it."""

    def __init__(self, message: str, command: list[str] | None = None, seed: int | None = None):
        super().__init__(message)
        self.command = command or []
        self.seed = seed


class LogCorrupt(DctError):
    """An MCAP log cannot be read (beyond what the tolerant scan recovers)."""


class LeaderProfileError(DctError):
    """A leader profile file is missing, malformed or too short."""

    exit_code = 2


class CheckpointError(DctError):
    """A checkpoint is missing from a run's log or does not fit the recipe's networks."""

    exit_code = 2
