"""Context components: what a task's context vector holds, in which unit, over which range.

A task declares its context once, as a :class:`ContextSpec` of :class:`ContextComponent` (name,
unit, valid range, meaning); its ``context_bounds()``, ``sample_context()``, the names of its
demonstrations' context columns, ``python -m executor run --help`` and the check of a user's
``--context`` all read that one declaration.

The valid range of a component is the range the demonstrations cover: conditioning the model
outside it extrapolates a linear regression of the weights on the context, so a value outside
is refused rather than executed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from scenarios.errors import ScenarioInputError


@dataclass(frozen=True)
class ContextComponent:
    """One entry of a context vector.

    Parameters
    ----------
    name : str
        Identifier, e.g. ``"plate_z"`` (a column header of ``contexts.csv``).
    unit : str
        Unit of the value, e.g. ``"m"``; empty when unknown (own demonstrations).
    low, high : float
        The valid range ``[low, high]``, in ``unit``.
    meaning : str
        What the value is, e.g. ``"plate (food surface) height"``.
    """

    name: str
    unit: str
    low: float
    high: float
    meaning: str = ""

    def __post_init__(self) -> None:
        if not self.name or not np.isfinite([self.low, self.high]).all() or self.low > self.high:
            raise ScenarioInputError(
                f"context component {self.name!r}: needs a name and finite low <= high, "
                f"got [{self.low}, {self.high}]"
            )

    def with_unit(self, value: float) -> str:
        """``value`` followed by the unit, e.g. ``"0.12 m"``."""
        return f"{value:g} {self.unit}".rstrip()

    def range_text(self) -> str:
        """The valid range with its unit, e.g. ``"[0.13, 0.2] m"``."""
        return f"[{self.low:g}, {self.high:g}] {self.unit}".rstrip()


@dataclass(frozen=True)
class ContextSpec:
    """The ordered components of a task's context vector (``d_s`` of them)."""

    components: tuple[ContextComponent, ...]

    def __post_init__(self) -> None:
        names = [c.name for c in self.components]
        if not names or len(set(names)) != len(names):
            raise ScenarioInputError(f"context components need distinct names, got {names}")

    @classmethod
    def from_demonstrations(cls, names: Sequence[str], contexts: np.ndarray,
                            unit: str = "") -> ContextSpec:
        """Components named ``names`` whose ranges are those of ``contexts`` ``(n, d_s)``."""
        contexts = np.asarray(contexts, dtype=float)
        return cls(tuple(
            ContextComponent(str(n), unit, float(lo), float(hi), "as demonstrated")
            for n, lo, hi in zip(names, contexts.min(axis=0), contexts.max(axis=0), strict=True)
        ))

    @property
    def size(self) -> int:
        """Number ``d_s`` of values."""
        return len(self.components)

    @property
    def names(self) -> tuple[str, ...]:
        """``(d_s,)`` component names, in order."""
        return tuple(c.name for c in self.components)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)``, each ``(d_s,)``."""
        return (np.array([c.low for c in self.components]),
                np.array([c.high for c in self.components]))

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A ``(d_s,)`` context drawn uniformly in :meth:`bounds`."""
        return rng.uniform(*self.bounds())

    def summary(self) -> str:
        """The names with their units: ``"plate_x, plate_y, in m"`` or ``"a in m, b in s"``."""
        units = {c.unit for c in self.components}
        if len(units) == 1:
            unit = units.pop()
            return ", ".join(self.names) + (f", in {unit}" if unit else "")
        return ", ".join(f"{c.name} in {c.unit}" if c.unit else c.name for c in self.components)

    def describe(self, indent: str = "  ") -> list[str]:
        """One line per component: name, valid range with unit, meaning."""
        width = max(len(c.name) for c in self.components)
        spans = [c.range_text() for c in self.components]
        span_width = max(len(s) for s in spans)
        return [f"{indent}{c.name:<{width}}  {s:<{span_width}}  {c.meaning}".rstrip()
                for c, s in zip(self.components, spans, strict=True)]

    def check(self, values: Sequence[float], owner: str) -> np.ndarray:
        """``values`` as a ``(d_s,)`` array, or an error naming every value that is wrong.

        Parameters
        ----------
        values : sequence of float
            A user's context, in the order of :attr:`components`.
        owner : str
            Who takes the context (a scenario name, a folder), for the message.

        Raises
        ------
        ScenarioInputError
            On a wrong count (the message says how many values and which), or values that are
            not finite or lie outside their range (the message names each with its range).
        """
        ctx = np.asarray(values, dtype=float).reshape(-1)
        if ctx.size != self.size:
            raise ScenarioInputError(
                f"{owner} takes {self.size} context values ({self.summary()}), got {ctx.size}"
            )
        problems = []
        for c, v in zip(self.components, ctx, strict=True):
            if not np.isfinite(v):
                problems.append(f"{c.name} = {v:g} is not a finite number")
            elif not c.low <= v <= c.high:
                problems.append(f"{c.name} = {c.with_unit(v)} is outside the demonstrated "
                                f"range {c.range_text()}")
        if problems:
            raise ScenarioInputError(
                f"{owner}: {len(problems)} of {self.size} context values refused: "
                + "; ".join(problems)
            )
        return ctx
