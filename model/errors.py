"""The model's exceptions: one small hierarchy, raised where bad input enters."""


class ModelError(Exception):
    """Base class of every error raised by :mod:`model`."""


class InvalidInputError(ModelError, ValueError):
    """An argument has the wrong shape, type, range, or holds NaN/inf."""


class InsufficientDataError(ModelError, ValueError):
    """Too few demonstrations or samples for the requested fit."""


class SingularCovarianceError(ModelError, ValueError):
    """A covariance block cannot be factorized even after regularization."""


class NotFittedError(ModelError, RuntimeError):
    """An estimator was used before ``fit``."""
