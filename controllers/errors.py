"""The controllers' exceptions (units and causes in the messages)."""


class ControllerError(Exception):
    """Base class of every error raised by :mod:`controllers`."""


class InvalidConfigurationError(ControllerError, ValueError):
    """A joint configuration, target or setting is malformed (shape, NaN, range)."""


class QPError(ControllerError, RuntimeError):
    """The differential-IK QP could not be solved."""


class QPInfeasibleError(QPError):
    """The QP's constraints admit no solution (or the solver says so)."""


class UnknownSolverError(ControllerError, ValueError):
    """The requested QP solver is not one that qpsolvers has here."""


class UnreachableTargetError(ControllerError):
    """Position-level inverse kinematics did not reach the target pose (error in mm)."""
