"""Limits on the TCP's translational motion, and the per-axis box that guarantees them.

Ruckig bounds each axis separately while the Panda's limits bound the norm of the TCP's
translational velocity, acceleration and jerk, so each axis gets the norm limit divided by
``sqrt(3)``: a box inside the ball, which guarantees the norm limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from executor.errors import SettingsError

_N_AXES = 3


@dataclass(frozen=True)
class CartesianLimits:
    """Limits on the norm of the TCP's translational motion.

    Parameters
    ----------
    v_max : float
        Velocity limit (m/s).
    a_max : float
        Acceleration limit (m/s^2).
    j_max : float
        Jerk limit (m/s^3).

    Raises
    ------
    SettingsError
        If a limit is not a finite positive number.
    """

    v_max: float
    a_max: float
    j_max: float

    def __post_init__(self) -> None:
        for name in ("v_max", "a_max", "j_max"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise SettingsError(f"CartesianLimits.{name} must be a finite number > 0, got "
                                    f"{value!r}")

    @property
    def per_axis(self) -> tuple[float, float, float]:
        """Per-axis bounds ``(v, a, j) / sqrt(3)`` whose box lies inside the norm ball."""
        k = 1.0 / np.sqrt(_N_AXES)
        return self.v_max * k, self.a_max * k, self.j_max * k


__all__ = ["CartesianLimits"]
