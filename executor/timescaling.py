"""Time scaling of a plan before execution: peaks against limits, and the uniform slow-down.

:func:`time_scaling` slows the whole plan down by the smallest factor that brings its peak
velocity, acceleration and jerk within the limits (a quantity of derivative order ``n`` shrinks
by ``s**n`` when the plan is slowed by ``s``). The peaks are the TCP's (:func:`cartesian_ratios`)
and the joints', estimated by position IK along the plan (:func:`resolve_joint_path`,
:func:`joint_ratios`): the Panda's joint acceleration limits bind long before its Cartesian
ones.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import make_interp_spline

from controllers.errors import ControllerError
from controllers.panda import PandaModel
from executor.errors import SettingsError
from executor.limits import CartesianLimits
from executor.reference import PlanCurve, SampledPlan


@dataclass(frozen=True)
class TimeScaling:
    """How much a plan is slowed down, and why.

    Attributes
    ----------
    factor : float
        Slow-down factor ``s >= 1`` (executed / planned duration).
    binding : str
        Name of the quantity that set the factor, ``"none"`` if the plan was feasible, or
        ``"off"`` if time scaling was switched off (the ratios are then the Cartesian ones,
        for information).
    ratios : dict of str to float
        Peak / limit of every checked quantity at the plan's own timing.
    """

    factor: float
    binding: str
    ratios: dict[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        """One line for a log: the factor and the binding limit."""
        if self.binding == "off":
            over = {k: v for k, v in self.ratios.items() if v > 1.0}
            if not over:
                return "time scaling off (the plan is within the Cartesian limits)"
            worst = max(over, key=over.__getitem__)
            return (f"time scaling off: at its own timing the plan reaches {over[worst]:.4g} x "
                    f"its {worst} limit (shaped to it instead)")
        if self.factor == 1.0:
            return "plan feasible at its own timing: not slowed down"
        return (f"plan slowed down by a factor {self.factor:.4g}: {self.binding} was "
                f"{self.ratios[self.binding]:.4g} x its limit")


def time_scaling(ratios: Mapping[str, tuple[float, int]], margin: float = 0.95) -> TimeScaling:
    """Smallest uniform slow-down that brings every peak within its limit.

    Slowing a plan by ``s`` divides a quantity of derivative order ``n`` (1 velocity,
    2 acceleration, 3 jerk) by ``s**n``. If any peak exceeds its limit, the factor is chosen so
    that the worst quantity ends at ``margin`` times its limit; a feasible plan is left at its
    timing.

    Parameters
    ----------
    ratios : mapping of str to (float, int)
        ``name -> (peak / limit, derivative order)`` at the plan's own timing.
    margin : float
        Fraction of the limit the slowed plan may use, in ``(0, 1]``.

    Returns
    -------
    TimeScaling

    Raises
    ------
    SettingsError
        If ``margin`` is out of range, a ratio is negative or not finite, or an order is not
        1, 2 or 3.
    """
    if not (0.0 < margin <= 1.0):
        raise SettingsError(f"time-scaling margin must be in (0, 1], got {margin}")
    for name, (ratio, order) in ratios.items():
        if not (np.isfinite(ratio) and ratio >= 0.0) or order not in (1, 2, 3):
            raise SettingsError(f"time scaling: bad ratio {ratio!r} or order {order!r} for "
                                f"{name!r}")
    plain = {name: float(ratio) for name, (ratio, _) in ratios.items()}
    if not ratios or max(plain.values()) <= 1.0:
        return TimeScaling(1.0, "none", plain)
    factors = {name: (ratio / margin) ** (1.0 / order) for name, (ratio, order) in ratios.items()}
    binding = max(factors, key=factors.__getitem__)
    return TimeScaling(max(1.0, factors[binding]), binding, plain)


def cartesian_ratios(reference: SampledPlan,
                     limits: CartesianLimits) -> dict[str, tuple[float, int]]:
    """Peak / per-axis limit of a sampled plan's TCP velocity, acceleration and jerk.

    Parameters
    ----------
    reference : SampledPlan
        The plan sampled at its own timing (``time_scale = 1``).
    limits : CartesianLimits
        Norm limits; compared per axis against :attr:`CartesianLimits.per_axis`, the bounds
        the shaper enforces.

    Returns
    -------
    dict of str to (float, int)
        ``{"cartesian_velocity": (ratio, 1), "cartesian_acceleration": (ratio, 2),
        "cartesian_jerk": (ratio, 3)}``, ready for :func:`time_scaling`.
    """
    v_box, a_box, j_box = limits.per_axis
    return {
        "cartesian_velocity": (float(np.abs(reference.velocity).max()) / v_box, 1),
        "cartesian_acceleration": (float(np.abs(reference.acceleration).max()) / a_box, 2),
        "cartesian_jerk": (float(np.abs(reference.jerk).max()) / j_box, 3),
    }


@dataclass(frozen=True)
class JointPath:
    """The plan resolved into joint space by position IK, to estimate joint peaks.

    Attributes
    ----------
    t : numpy.ndarray, shape (n_samples,)
        Plan times of the samples (s), from 0.
    q : numpy.ndarray, shape (n_samples, 7)
        Joint configurations (rad).
    unreachable_at : float or None
        Plan time (s) of the first sample IK could not reach, None if all were reached; the
        path then stops at the last reached sample.
    """

    t: np.ndarray
    q: np.ndarray
    unreachable_at: float | None


def resolve_joint_path(curve: PlanCurve, robot: PandaModel, q_start: np.ndarray,
                       hold_rotation: np.ndarray | None = None, max_step_s: float = 0.02,
                       min_samples: int = 100, max_samples: int = 1000) -> JointPath:
    """Solve position IK along a plan, each sample warm-started from the previous one.

    Warm starting keeps the solution on one branch, close to the path the differential IK
    follows from the same start (both take the smallest joint motion), which is what makes its
    derivatives a usable estimate of the executed joint velocities and accelerations.

    Parameters
    ----------
    curve : PlanCurve
        The plan's curve, at its own timing.
    robot : PandaModel
        Provides ``ik(position, rotation, q0)``.
    q_start : numpy.ndarray, shape (7,)
        Configuration at the plan's first point (rad).
    hold_rotation : numpy.ndarray, shape (3, 3), optional
        Orientation to hold when the plan has none (the differential IK holds the starting
        one); ignored for a plan with orientations.
    max_step_s : float
        Largest spacing of the samples (s).
    min_samples, max_samples : int
        Bounds on the number of samples (short plans are sampled more finely, long ones more
        coarsely).

    Returns
    -------
    JointPath
    """
    n = int(np.clip(np.ceil(curve.duration / max_step_s), min_samples, max_samples))
    t = np.linspace(0.0, curve.duration, n + 1)
    positions = curve.position(t)
    if curve.oriented:
        rotations = curve.rotation(t).as_matrix()
    else:
        rotations = np.broadcast_to(hold_rotation, (t.size, 3, 3))
    qs = np.empty((t.size, q_start.size))
    qs[0] = q_start
    for i in range(1, t.size):
        try:
            qs[i] = robot.ik(positions[i], rotations[i], q0=qs[i - 1], tol=1e-7)
        except ControllerError:
            return JointPath(t[:i].copy(), qs[:i], float(t[i]))
    return JointPath(t, qs, None)


def joint_ratios(path: JointPath, v_max: np.ndarray, a_max: np.ndarray,
                 j_max: np.ndarray) -> dict[str, tuple[float, int]]:
    """Peak / limit of the joint velocity, acceleration and jerk along a joint path.

    The samples are interpolated by a quintic spline (C4, so the jerk is continuous) and its
    derivatives evaluated on a grid four times finer than the samples.

    Parameters
    ----------
    path : JointPath
        From :func:`resolve_joint_path`, at the plan's own timing.
    v_max, a_max, j_max : numpy.ndarray, shape (7,)
        Joint limits (rad/s, rad/s^2, rad/s^3).

    Returns
    -------
    dict of str to (float, int)
        ``{"joint_velocity": (ratio, 1), "joint_acceleration": (ratio, 2),
        "joint_jerk": (ratio, 3)}`` (the worst joint each), ready for :func:`time_scaling`;
        empty if the path has fewer than 6 samples.
    """
    if path.t.size < 6:
        return {}
    spline = make_interp_spline(path.t, path.q, k=5, axis=0)
    grid = np.linspace(path.t[0], path.t[-1], 4 * path.t.size)
    return {
        "joint_velocity": (float((np.abs(spline(grid, 1)) / v_max).max()), 1),
        "joint_acceleration": (float((np.abs(spline(grid, 2)) / a_max).max()), 2),
        "joint_jerk": (float((np.abs(spline(grid, 3)) / j_max).max()), 3),
    }


__all__ = ["JointPath", "TimeScaling", "cartesian_ratios", "joint_ratios",
           "resolve_joint_path", "time_scaling"]
