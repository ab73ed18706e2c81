"""Configuration of the differential-IK controller (:class:`IKSettings`), checked on creation."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from controllers.errors import InvalidConfigurationError
from controllers.solvers import check_solver


@dataclass
class IKSettings:
    """Configuration of :class:`~controllers.diffik.DiffIKController` (and its fused form).

    Attributes
    ----------
    solver : str
        QP solver: "daqp", "osqp" or "proxqp".
    position_gain, orientation_gain : float
        Feedback gains on the TCP position and orientation errors (1/s); keep them below
        ``1 / dt``.
    position_deceleration, orientation_deceleration : float
        Deceleration (m/s^2, rad/s^2) of the square-root feedback law that replaces the
        proportional one for large errors (see :class:`~controllers.tasks.FrameTask`).
    orientation_weight : float
        Weight of the rotation rows relative to the translation rows (m^2/rad^2).
    posture_weight : float
        Weight of the posture task relative to the translation rows; the posture reference is
        the configuration given to :meth:`DiffIKController.reset`.
    posture_gain : float
        Gain of the posture task (1/s).
    damping : float
        Base Levenberg–Marquardt damping (relative to the translation rows).
    singular_damping : float
        Extra damping reached at a singularity.
    manipulability_threshold : float
        Manipulability ``sqrt(det(J J^T))`` below which the extra damping grows.
    dt : float
        Control period (s).
    velocity_scale, acceleration_scale : float
        Fractions in (0, 1] of Franka's joint velocity and acceleration limits used as bounds.
    solver_tolerance : float
        Target accuracy of the command (rad/s), mapped to each solver's own settings.
    braking_fraction : float
        Fraction in (0, 1] of the acceleration bound assumed when braking toward a position
        limit. Below 1 it leaves slack so that a measured configuration slightly ahead of the
        commanded one (simulator tracking error) does not empty the bounds near a limit: with
        0.9 the slack is 0.1 a_max dt per period.
    position_margin : float
        Distance (rad) kept inside each joint position limit by the position bounds, >= 0.
        The executor keeps one so that its stop check, which allows for the jerk ramp of a
        real brake, never trips on a reference that rides the QP's braking curve.
    cartesian_velocity_limit : bool
        Also bound the TCP translation speed by Franka's 1.7 m/s (six inequality rows).
    unconstrained_shortcut : bool
        Skip the solver when no constraint is active. The QP is strictly convex (the posture
        and damping terms add ``mu I``, ``mu > 0``, to ``J^T J``) with box bounds and
        optional rows only, so when its unconstrained minimizer ``-H^-1 c`` (one Cholesky
        solve) satisfies every bound and row exactly, it is the QP's optimum (KKT conditions
        with zero multipliers), the very point the solver would return. While tracking, no
        limit is active in most periods, and the solve is a few µs instead of a solver call;
        otherwise the configured solver runs as without the shortcut. Only
        :class:`~controllers.diffik_fused.FusedDiffIKController` with its default task and
        limit lists uses it (edited lists may lose the strict convexity); see its
        ``n_shortcut``.
    """

    solver: str = "daqp"
    position_gain: float = 100.0
    orientation_gain: float = 100.0
    position_deceleration: float = 2.0
    orientation_deceleration: float = 5.0
    orientation_weight: float = 1.0
    posture_weight: float = 1e-3
    posture_gain: float = 1.0
    damping: float = 1e-6
    singular_damping: float = 1e-2
    manipulability_threshold: float = 0.01
    dt: float = 1e-3
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0
    solver_tolerance: float = 1e-9
    braking_fraction: float = 0.9
    position_margin: float = 0.0
    cartesian_velocity_limit: bool = False
    unconstrained_shortcut: bool = True

    def __post_init__(self) -> None:
        check_solver(self.solver)
        if not isinstance(self.unconstrained_shortcut, bool):
            raise InvalidConfigurationError("IKSettings.unconstrained_shortcut must be a bool, "
                                            f"got {self.unconstrained_shortcut!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("solver", "cartesian_velocity_limit", "unconstrained_shortcut"):
                continue
            if not (isinstance(value, int | float) and np.isfinite(value) and value >= 0):
                raise InvalidConfigurationError(f"IKSettings.{f.name} must be a finite number "
                                                f">= 0, got {value!r}")
        for name in ("dt", "solver_tolerance"):
            if getattr(self, name) <= 0:
                raise InvalidConfigurationError(f"IKSettings.{name} must be > 0")
        for name in ("velocity_scale", "acceleration_scale", "braking_fraction"):
            if not 0 < getattr(self, name) <= 1:
                raise InvalidConfigurationError(f"IKSettings.{name} must be in (0, 1], got "
                                                f"{getattr(self, name)}")
        if self.position_margin > 0.1:
            raise InvalidConfigurationError(f"IKSettings.position_margin must be in [0, 0.1] "
                                            f"rad, got {self.position_margin}")
        if max(self.position_gain, self.orientation_gain) * self.dt >= 1:
            raise InvalidConfigurationError("feedback gains must stay below 1 / dt, else the "
                                            "discrete loop overshoots")
