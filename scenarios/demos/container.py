"""Demonstration sets: the :class:`Demos` container and the small helpers scenarios share.

A demonstration set is a list of timed Cartesian paths in the robot base frame, of possibly
different lengths and durations, with an optional context vector per demonstration. Own
demonstrations are read from and written to files by :mod:`scenarios.demos.files`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from scenarios.errors import ScenarioInputError

_DEFAULT_SEED = 0


@dataclass(frozen=True, eq=False)
class Demos:
    """A set of demonstrations in the robot base frame, validated on construction.

    Parameters
    ----------
    times : list of ndarray
        Per demonstration ``(n_i,)`` s, starting at 0 and strictly increasing.
    positions : list of ndarray
        Per demonstration ``(n_i, d)`` m, the same ``d`` for all demonstrations.
    contexts : ndarray or None
        ``(n_demos, d_s)`` context of each demonstration, or None.
    context_names : tuple of str
        ``(d_s,)`` names of the context variables; empty when ``contexts`` is None.
    source : str
        Where the data come from, e.g. ``"synthetic (seeded)"``.

    The arrays are copied and made read-only, so a set can be shared safely.

    Raises
    ------
    ScenarioInputError
        On inconsistent lengths or dimensions, NaN/inf, or times that do not start at 0 or do
        not increase.
    """

    times: list[np.ndarray]
    positions: list[np.ndarray]
    contexts: np.ndarray | None = None
    context_names: tuple[str, ...] = field(default=())
    source: str = "unknown"

    def __post_init__(self) -> None:
        times = [_frozen(t, f"times[{i}]") for i, t in enumerate(_as_list(self.times, "times"))]
        positions = [
            _frozen(p, f"positions[{i}]")
            for i, p in enumerate(_as_list(self.positions, "positions"))
        ]
        if not times:
            raise ScenarioInputError("a demonstration set needs at least one demonstration")
        if len(times) != len(positions):
            raise ScenarioInputError(
                f"{len(times)} time vectors but {len(positions)} position arrays; "
                "give one of each per demonstration"
            )
        dim = None
        for i, (t, p) in enumerate(zip(times, positions, strict=True)):
            _check_times(t, f"times[{i}]")
            if p.ndim != 2 or p.shape[0] != t.shape[0] or p.shape[1] < 1:
                raise ScenarioInputError(
                    f"positions[{i}] has shape {p.shape}; expected ({t.shape[0]}, d) to match "
                    f"times[{i}]"
                )
            dim = p.shape[1] if dim is None else dim
            if p.shape[1] != dim:
                raise ScenarioInputError(
                    f"positions[{i}] is {p.shape[1]}-D but positions[0] is {dim}-D; "
                    "all demonstrations need the same dimension"
                )
        names = tuple(self.context_names)
        contexts = self.contexts
        if contexts is None:
            if names:
                raise ScenarioInputError("context_names given without contexts")
        else:
            contexts = _frozen(contexts, "contexts")
            if contexts.ndim != 2 or contexts.shape[0] != len(times) or contexts.shape[1] < 1:
                raise ScenarioInputError(
                    f"contexts has shape {contexts.shape}; expected ({len(times)}, d_s), "
                    "one row per demonstration"
                )
            if len(names) != contexts.shape[1]:
                raise ScenarioInputError(
                    f"{len(names)} context_names for {contexts.shape[1]} context columns"
                )
            if any(not isinstance(n, str) or not n for n in names) or len(set(names)) < len(names):
                raise ScenarioInputError(f"context_names must be distinct non-empty str: {names}")
        if not isinstance(self.source, str) or not self.source or "\n" in self.source:
            raise ScenarioInputError("source must be a non-empty single-line str")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "contexts", contexts)
        object.__setattr__(self, "context_names", names)

    @property
    def n_demos(self) -> int:
        """Number of demonstrations."""
        return len(self.times)

    @property
    def dim(self) -> int:
        """Dimension ``d`` of the positions."""
        return self.positions[0].shape[1]

    @property
    def n_context(self) -> int:
        """Number ``d_s`` of context variables (0 without context)."""
        return 0 if self.contexts is None else self.contexts.shape[1]

    @property
    def durations(self) -> np.ndarray:
        """``(n_demos,)`` s, the last time stamp of each demonstration."""
        return np.array([t[-1] for t in self.times])


def as_generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    """Return ``rng`` as a Generator; None gives the fixed default seed 0 (reproducible sets)."""
    if rng is None:
        return np.random.default_rng(_DEFAULT_SEED)
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise ScenarioInputError(
        f"rng must be a numpy.random.Generator, an int seed or None, not {rng!r}"
    )


def check_n_demos(n_demos: int | None, default: int, maximum: int | None = None) -> int:
    """Validate a requested number of demonstrations (None gives ``default``)."""
    if n_demos is None:
        return default
    if isinstance(n_demos, bool) or not isinstance(n_demos, int | np.integer) or n_demos < 1:
        raise ScenarioInputError(f"n_demos must be a positive int, got {n_demos!r}")
    if maximum is not None and n_demos > maximum:
        raise ScenarioInputError(f"n_demos={n_demos} but only {maximum} demonstrations exist")
    return int(n_demos)


def scene_box(
    name: str,
    half_extents: Sequence[float],
    position: Sequence[float],
    rgb: Sequence[float],
) -> dict:
    """A scene object: a box of ``half_extents`` (3,) m centred at ``position`` (3,) m, opaque."""
    return {
        "name": name,
        "shape": "box",
        "half_extents": tuple(float(v) for v in half_extents),
        "position": tuple(float(v) for v in position),
        "rgba": (*(float(v) for v in rgb), 1.0),
    }


def _as_list(value: object, name: str) -> list:
    if isinstance(value, np.ndarray) and value.ndim >= 2:
        return list(value)
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ScenarioInputError(f"{name} must be a list of arrays, one per demonstration")
    return list(value)


def _frozen(value: object, name: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ScenarioInputError(f"{name} is not a numeric array ({exc})") from exc
    if not np.isfinite(array).all():
        raise ScenarioInputError(f"{name} holds NaN or inf; every value must be finite")
    array.setflags(write=False)
    return array


def _check_times(t: np.ndarray, name: str) -> None:
    if t.ndim != 1 or t.shape[0] < 2:
        raise ScenarioInputError(f"{name} has shape {t.shape}; expected (n_i,) with n_i >= 2")
    if t[0] != 0.0:
        raise ScenarioInputError(f"{name} starts at {t[0]!r} s; demonstrations start at t = 0")
    if (np.diff(t) <= 0).any():
        raise ScenarioInputError(f"{name} is not strictly increasing")
