"""A plan as a curve, and that curve sampled on the control grid: the reference the loop tracks.

:class:`PlanCurve` is built once per run from a :class:`~executor.plan.Plan` (a C2 interpolant
of its points); every later use of the plan (the peaks of its time scaling, the IK along it,
the reference on the control grid) evaluates that one curve. :class:`SampledPlan` is the curve
on the grid ``t = 0, dt, 2 dt, ...``, optionally slowed down.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from executor.errors import PlanError

if TYPE_CHECKING:
    from executor.plan import Plan


@dataclass(frozen=True, eq=False)
class SampledPlan:
    """A plan resampled onto the control grid: the reference the executor tracks.

    Attributes
    ----------
    t : numpy.ndarray, shape (n_steps,)
        Execution times ``0, dt, 2 dt, ...`` (s).
    position, velocity, acceleration, jerk : numpy.ndarray, shape (n_steps, 3)
        TCP reference (m, m/s, m/s^2, m/s^3), already slowed down by :attr:`time_scale`.
    orientation : numpy.ndarray, shape (n_steps, 4) or None
        Unit quaternions ``(x, y, z, w)``.
    angular_velocity : numpy.ndarray, shape (n_steps, 3) or None
        Angular velocity in the base frame (rad/s).
    dt : float
        Grid step (s).
    time_scale : float
        Slow-down factor applied (executed / planned duration).
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    orientation: np.ndarray | None
    angular_velocity: np.ndarray | None
    dt: float
    time_scale: float

    @property
    def n_steps(self) -> int:
        """Number of control ticks."""
        return int(self.t.size)


class PlanCurve:
    """A plan's C2 interpolant, built once.

    Positions use a not-a-knot cubic spline (C2, exact for cubic polynomials), whose
    derivatives give the velocity, acceleration and jerk; orientations use scipy's
    :class:`~scipy.spatial.transform.RotationSpline` (C2 in the rotation vector) rather than
    piecewise Slerp, whose angular velocity would jump at every plan point.

    Parameters
    ----------
    plan : Plan
    """

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        self.t0 = float(plan.t[0])
        self.duration = plan.duration
        self._spline = CubicSpline(plan.t, plan.position, axis=0)
        self._rotations = (None if plan.orientation is None
                           else RotationSpline(plan.t, Rotation.from_quat(plan.orientation)))

    @property
    def oriented(self) -> bool:
        """Whether the plan prescribes orientations."""
        return self._rotations is not None

    def position(self, tau: np.ndarray) -> np.ndarray:
        """TCP positions (m), shape ``(n, 3)``, at plan times ``tau`` (s, from the first point)."""
        return self._spline(self.t0 + np.asarray(tau, float))

    def rotation(self, tau: np.ndarray) -> Rotation | None:
        """TCP orientations at plan times ``tau`` (s, from the first point), or None."""
        if self._rotations is None:
            return None
        return self._rotations(self.t0 + np.asarray(tau, float))

    def sample(self, rate_hz: float, time_scale: float = 1.0) -> SampledPlan:
        """The curve on a control grid, optionally slowed down.

        Slowing down by ``time_scale = s`` maps plan time ``tau`` to execution time
        ``s * tau``: velocities scale by ``1/s``, accelerations by ``1/s**2`` and jerks by
        ``1/s**3``.

        Parameters
        ----------
        rate_hz : float
            Control rate (Hz); the grid step is ``1 / rate_hz`` s.
        time_scale : float
            Slow-down factor ``s >= 1`` (1 executes the plan at its own timing).

        Returns
        -------
        SampledPlan
            The reference on ``t = 0, dt, 2 dt, ...``; the last sample is the plan's last point.

        Raises
        ------
        PlanError
            If ``rate_hz`` or ``time_scale`` is not a finite number in range.
        """
        source = self.plan.source
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise PlanError(f"{source}: rate_hz must be a positive number, got {rate_hz}")
        if not (np.isfinite(time_scale) and time_scale >= 1.0):
            raise PlanError(f"{source}: time_scale must be >= 1, got {time_scale}")
        dt = 1.0 / rate_hz
        s = float(time_scale)
        total = s * self.duration
        n_steps = int(np.ceil(total / dt - 1e-9)) + 1
        t = np.arange(n_steps) * dt
        tau = self.t0 + np.minimum(t, total) / s
        spline = self._spline
        orientation = angular_velocity = None
        if self._rotations is not None:
            rotations = self._rotations(tau)
            orientation = rotations.as_quat()
            # RotationSpline's rates are body-frame (R^T dR/dt); the controller wants base frame.
            angular_velocity = rotations.apply(self._rotations(tau, 1)) / s
        return SampledPlan(t=t, position=spline(tau), velocity=spline(tau, 1) / s,
                           acceleration=spline(tau, 2) / s**2, jerk=spline(tau, 3) / s**3,
                           orientation=orientation, angular_velocity=angular_velocity, dt=dt,
                           time_scale=s)


__all__ = ["PlanCurve", "SampledPlan"]
