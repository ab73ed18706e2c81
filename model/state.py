"""Checked reading of a saved model state: every field is validated and named when it is wrong.

A model's state is a JSON-able ``meta`` dict plus a dict of float arrays (see
:mod:`model.serialization` for the file that holds them). Each class restores itself from its
state with a :class:`StateReader`, which refuses a missing field, a wrong type or shape, NaN or
inf, a covariance that is not symmetric positive semi-definite and values out of range with an
:class:`~model.errors.InvalidInputError` that says which field of which part is wrong.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .errors import InvalidInputError

__all__ = ["StateReader", "MAX_DIM"]

#: Largest size of any axis of a saved array; anything bigger is not a model of this package.
MAX_DIM = 100_000


class StateReader:
    """Validated access to ``meta`` and ``arrays`` of one part of a saved model.

    Parameters
    ----------
    meta : mapping
        JSON values of the part.
    arrays : mapping of str to ndarray
        Its arrays (names without the part's prefix).
    what : str
        Name of the part, used in error messages (e.g. ``"promp"``).
    """

    def __init__(self, meta: Mapping, arrays: Mapping[str, np.ndarray], what: str):
        if not isinstance(meta, Mapping):
            raise InvalidInputError(f"{what}: the saved description is not a JSON object")
        self.meta_values, self.arrays, self.what = meta, arrays, what

    def fail(self, message: str) -> InvalidInputError:
        """An error about this part."""
        return InvalidInputError(f"{self.what}: {message}")

    # ------------------------------------------------------------------- meta
    def value(self, key: str, types: type | tuple[type, ...]):
        """A meta value of one of ``types`` (bool is never an int here)."""
        if key not in self.meta_values:
            raise self.fail(f"{key!r} is missing")
        v = self.meta_values[key]
        allowed = types if isinstance(types, tuple) else (types,)
        if (isinstance(v, bool) and bool not in allowed) or not isinstance(v, allowed):
            names = " or ".join(t.__name__ for t in allowed)
            raise self.fail(f"{key!r} must be {names}, got {v!r}")
        return v

    def integer(self, key: str, low: int, high: int) -> int:
        """An int meta value in [low, high]."""
        v = self.value(key, int)
        if not low <= v <= high:
            raise self.fail(f"{key!r} = {v} is outside [{low}, {high}]")
        return int(v)

    def number(self, key: str, low: float = -np.inf, high: float = np.inf,
               allow_none: bool = False) -> float | None:
        """A finite float meta value in [low, high] (or None if allowed)."""
        v = self.value(key, (int, float, type(None)) if allow_none else (int, float))
        if v is None:
            return None
        if not (np.isfinite(v) and low <= v <= high):
            raise self.fail(f"{key!r} = {v!r} is not a finite number in [{low}, {high}]")
        return float(v)

    def choice(self, key: str, options: Sequence[str]) -> str:
        """A str meta value among ``options``."""
        v = self.value(key, str)
        if v not in options:
            raise self.fail(f"{key!r} = {v!r} is not one of {tuple(options)}")
        return v

    # ----------------------------------------------------------------- arrays
    def array(self, name: str, shape: Sequence[int | None], *, dtype=np.float64) -> np.ndarray:
        """A finite array of the given shape (None: any size, at least 1, at most MAX_DIM)."""
        if name not in self.arrays:
            raise self.fail(f"array {name!r} is missing")
        a = np.asarray(self.arrays[name])
        if a.dtype != dtype:
            raise self.fail(f"array {name!r} has dtype {a.dtype}, expected {np.dtype(dtype)}")
        if a.ndim != len(shape) or any(
            (s is None and not 1 <= n <= MAX_DIM) or (s is not None and n != s)
            for n, s in zip(a.shape, shape, strict=True)
        ):
            want = tuple("n" if s is None else s for s in shape)
            raise self.fail(f"array {name!r} has shape {a.shape}, expected {want}")
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise self.fail(f"array {name!r} holds NaN or inf")
        return a

    def covariance(self, name: str, n: int) -> np.ndarray:
        """A symmetric positive semi-definite (n, n) array."""
        c = self.array(name, (n, n))
        scale = max(float(np.abs(c).max(initial=0.0)), np.finfo(float).tiny)
        if np.abs(c - c.T).max(initial=0.0) > 1e-10 * scale:
            raise self.fail(f"covariance {name!r} is not symmetric")
        if n and np.linalg.eigvalsh(c)[0] < -1e-8 * scale:
            raise self.fail(f"covariance {name!r} is not positive semi-definite")
        return c

    def positive(self, name: str, shape: Sequence[int | None]) -> np.ndarray:
        """An array of the given shape whose entries are all > 0."""
        a = self.array(name, shape)
        if np.any(a <= 0):
            raise self.fail(f"array {name!r} must be > 0")
        return a

    def increasing_times(self, name: str) -> np.ndarray:
        """A 1-D time grid (s) from 0, strictly increasing, of at least 2 samples."""
        t = self.array(name, (None,))
        if len(t) < 2 or t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise self.fail(f"time grid {name!r} must start at 0 s and increase (>= 2 samples)")
        return t
