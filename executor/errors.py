"""The executor's exceptions."""


class ExecutorError(Exception):
    """Base class of every error raised by :mod:`executor`."""


class PlanError(ExecutorError, ValueError):
    """A Cartesian plan is malformed: shape, NaN/inf, non-increasing times, bad file."""


class SimulationError(ExecutorError, RuntimeError):
    """The simulator could not be set up or stepped."""


class SettingsError(ExecutorError, ValueError):
    """An executor setting or a scene description is out of range or malformed."""


class ShapingError(ExecutorError, RuntimeError):
    """The online trajectory shaper (ruckig) rejected its input or failed to compute."""
