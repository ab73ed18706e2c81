"""The shaper's ticks computed a batch ahead: the same ruckig calls, out of the tick's way.

The shaped reference depends on the reference and the shaper's own state only, never on the
arm's: :class:`~executor.shaping.CartesianShaper` is open loop. :class:`BatchedShaper` therefore
runs it ``batch`` ticks ahead of the loop, in the same order, and hands each tick's result out
when the loop reaches it, with the counters (``n_limited``, ``n_junctions``, ``at_rest``) as they
were after that tick and any :class:`~executor.errors.ShapingError` raised at the tick it was
raised at. The results are the plain shaper's by construction (the same calls on the same
state; tests/test_shaping_batched.py compares them tick by tick and on whole runs).

Why: inside the loop every ruckig update follows a PyBullet step and the controller's numpy
and Pinocchio calls, which have evicted ruckig's code and data from the caches; a batch of
updates in a row runs them warm. Measured in docs/design.md ("Executor: reliability and speed,
measured"). A run that stops early has computed up to ``batch - 1`` ticks it does not use.
"""

from __future__ import annotations

import numpy as np

from executor.errors import ShapingError
from executor.shaping import CartesianShaper

#: Ticks computed per batch (a few ms of ruckig at most).
BATCH_TICKS = 256


class BatchedShaper:
    """:class:`~executor.shaping.CartesianShaper` run ``batch`` ticks ahead of its caller.

    Parameters
    ----------
    shaper : CartesianShaper
        The shaper to run, freshly reset (at tick 0); it belongs to this object from now on.
    batch : int
        Ticks computed at once, >= 1.

    Attributes
    ----------
    n_limited, n_junctions, at_rest
        The shaper's, as they were after the last tick returned by :meth:`advance`.
    reference, limits, dt
        The shaper's.
    """

    def __init__(self, shaper: CartesianShaper, batch: int = BATCH_TICKS) -> None:
        if batch < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        self.shaper, self.batch = shaper, int(batch)
        self.reference, self.limits, self.dt = shaper.reference, shaper.limits, shaper.dt
        self._restart()

    def _restart(self) -> None:
        shaper = self.shaper
        self.n_limited, self.n_junctions = shaper.n_limited, shaper.n_junctions
        self.at_rest = shaper.at_rest
        self._rows: list = []
        self._last_k = 0
        self._start = self._end = 1

    def reset(self, position: np.ndarray, velocity: np.ndarray | None = None,
              acceleration: np.ndarray | None = None) -> None:
        """:meth:`CartesianShaper.reset`: the shaped state at tick 0; nothing computed ahead."""
        self.shaper.reset(position, velocity, acceleration)
        self._restart()

    def advance(self, k: int) -> tuple[list[float], list[float], list[float], bool]:
        """:meth:`CartesianShaper.advance`: the shaped state at tick ``k``, computed ahead.

        Raises
        ------
        ShapingError
            If ticks are skipped, or where the shaper raised it (at the same tick).
        """
        if k != self._last_k + 1:
            raise ShapingError(f"shaper stepped to tick {k} after tick {self._last_k}; call "
                               "step(k) with consecutive k after reset()")
        self._last_k = k
        if k >= self._end:
            self._compute(k)
        row = self._rows[k - self._start]
        if isinstance(row, ShapingError):
            raise row
        position, velocity, acceleration, limited, self.n_limited, self.n_junctions, \
            self.at_rest = row
        return position, velocity, acceleration, limited

    def _compute(self, k: int) -> None:
        """Ticks ``k, k + 1, ...`` up to a batch, or up to and including an error."""
        shaper, rows = self.shaper, []
        append = rows.append
        for tick in range(k, k + self.batch):
            try:
                position, velocity, acceleration, limited = shaper.advance(tick)
            except ShapingError as exc:
                append(exc)
                break
            append((position, velocity, acceleration, limited, shaper.n_limited,
                    shaper.n_junctions, shaper.at_rest))
        self._rows, self._start, self._end = rows, k, k + len(rows)


__all__ = ["BATCH_TICKS", "BatchedShaper"]
