"""The scenarios' exceptions: one small hierarchy, raised where bad input enters."""


class ScenarioError(Exception):
    """Base class of every error raised by :mod:`scenarios`."""


class ScenarioInputError(ScenarioError, ValueError):
    """An argument is invalid: wrong shape or range, NaN/inf, or an unknown name."""


class DemoFileError(ScenarioError, ValueError):
    """A demonstration file or folder is malformed; the message names the file and the problem."""
