"""argparse value types that refuse a bad option value where it is typed.

Each raises :class:`argparse.ArgumentTypeError`, which the parser reports in one line with exit
status 2 (:class:`scenarios.cli.contract.Parser`), before anything runs.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _number(text: str, kind: type) -> int | float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def integer_at_least(minimum: int) -> Callable[[str], int]:
    """The type of a count: an integer >= ``minimum``."""

    def count(text: str) -> int:
        value = _number(text, int)
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text}")
        return value

    return count


positive_int = integer_at_least(1)
non_negative_int = integer_at_least(0)
#: Sample sizes whose spread is measured (diversity, a REPS update) need two draws at least.
sample_size = integer_at_least(2)


def seed(text: str) -> int:
    """A seed of :func:`numpy.random.default_rng`: an integer >= 0."""
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed is an integer >= 0, got {text}")
    return value


def jobs(text: str) -> int:
    """Parallel executions: an integer >= 1, or -1 for one per CPU."""
    value = _number(text, int)
    if value < 1 and value != -1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, or -1 (all CPUs), got {text}")
    return value


def finite_float(text: str) -> float:
    """Any finite number."""
    return _number(text, float)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text, float)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text, float)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text}")
    return value


def unit_interval(text: str) -> float:
    """A number in [0, 1] (a covariance scale)."""
    value = _number(text, float)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a number in [0, 1], got {text}")
    return value
