"""The executor's exceptions: one small hierarchy, raised where bad input enters.

Every :class:`ExecutorError` that is also a :class:`ValueError` is bad input (the command
line's exit status 2). A fault of the arm is not an exception: it is a run's status
(:mod:`executor.status`).
"""


class ExecutorError(Exception):
    """Base class of every error raised by :mod:`executor`."""


class PlanError(ExecutorError, ValueError):
    """A Cartesian plan is malformed (shape, NaN/inf, non-increasing times, bad file) or too
    long to run (its duration or its log beyond the settings' caps)."""


class SimulationError(ExecutorError, RuntimeError):
    """The simulator could not be set up or stepped."""


class SettingsError(ExecutorError, ValueError):
    """An executor setting or a scene description is out of range or malformed."""


class ShapingError(ExecutorError, RuntimeError):
    """The online trajectory shaper (ruckig) rejected its input or failed to compute."""


class RunFolderError(ExecutorError, ValueError):
    """A run folder cannot be written: it names a file, or holds files the executor did not
    write (pass ``overwrite``), or its parent cannot be created."""


class RunFolderBusyError(RunFolderError):
    """Another process is writing the same run folder (its lock is held)."""
