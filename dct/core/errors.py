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


class RunCorrupt(RunNotFound):
    """A run folder exists but its run.json is damaged, or the folder is a link out of the registry."""


class RunFinished(DctError):
    """A resume of a run that already reached its steps (it would only add an empty segment)."""

    exit_code = 2


class InputError(DctError):
    """A file or folder the user named cannot be read or written (OS error, not text, too large)."""

    exit_code = 2


class PhysicsDiverged(DctError):
    """A state of the simulation became non-finite (NaN or infinite): the message names step and vehicle."""

    exit_code = 2


class SimCrashed(DctError):
    """The simulator failed; carries the command line and seed needed to reproduce it."""

    def __init__(self, message: str, command: list[str] | None = None, seed: int | None = None):
        super().__init__(message)
        self.command = command or []
        self.seed = seed


class LogCorrupt(DctError):
    """An MCAP log cannot be read (beyond what the tolerant scan recovers)."""

    exit_code = 2


class LeaderProfileError(DctError):
    """A leader profile file is missing, malformed or too short."""

    exit_code = 2


class CheckpointError(DctError):
    """A checkpoint is missing from a run's log or does not fit the recipe's networks."""

    exit_code = 2


class RayAuthError(DctError):
    """`--ray ADDRESS` with Ray's token authentication on: no token on this machine, or one the cluster
    refuses; the message says where Ray looked and how to get the cluster's token."""

    exit_code = 2


class PolicyError(DctError):
    """A shipped policy is unknown, damaged, or does not fit the recipe it is evaluated on."""

    exit_code = 2


class ControllerError(DctError):
    """A controller outside dct (a plugin) cannot be loaded or built, or returned an unusable action: the
    message names the plugin and what is wrong (missing module, class or method, its constructor's error,
    the env, episode and step of a non-finite command)."""

    exit_code = 2
