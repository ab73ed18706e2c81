"""Before the loop starts: start configuration, limits, time scaling and the control-grid
reference of a run (:func:`prepare_run`, returning a :class:`RunSetup`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from controllers.errors import UnreachableTargetError
from controllers.panda import PandaModel
from executor.faults import Fault
from executor.limits import CartesianLimits
from executor.plan import Plan, SampledPlan
from executor.settings import ExecutorSettings
from executor.timescaling import (
    TimeScaling,
    cartesian_ratios,
    joint_ratios,
    resolve_joint_path,
    time_scaling,
)


@dataclass
class RunSetup:
    """Everything the loop needs that is computed before it starts (by :func:`prepare_run`).

    Attributes
    ----------
    robot : PandaModel
    reference : SampledPlan
        The time-scaled reference on the control grid.
    rotations : numpy.ndarray, shape (n_steps, 3, 3), or None
        Target orientations; None holds the starting one.
    omega : numpy.ndarray, shape (n_steps, 3), or None
        Base-frame angular velocity over each period (rad/s).
    q_start : numpy.ndarray, shape (7,)
        IK solution at the plan's first point (rad).
    cartesian : CartesianLimits
    scaling : TimeScaling
    unreachable_at_s : float or None
        Plan time (s) from which IK finds no configuration.
    unreachable_tick : int or None
        The reference tick of that time, after time scaling.
    """

    robot: PandaModel
    reference: SampledPlan
    rotations: np.ndarray | None
    omega: np.ndarray | None
    q_start: np.ndarray
    cartesian: CartesianLimits
    scaling: TimeScaling
    unreachable_at_s: float | None
    unreachable_tick: int | None


def prepare_run(plan: Plan, settings: ExecutorSettings, robot: PandaModel) -> RunSetup:
    """Start configuration, limits, time scaling and the reference on the control grid.

    Raises
    ------
    Fault
        ``unreachable`` if IK finds no configuration at the plan's first point.
    """
    lim = robot.limits
    cartesian = CartesianLimits(
        lim.cartesian_v_max if settings.cartesian_v_max is None else settings.cartesian_v_max,
        lim.cartesian_a_max if settings.cartesian_a_max is None else settings.cartesian_a_max,
        lim.cartesian_j_max if settings.cartesian_j_max is None else settings.cartesian_j_max,
    )
    r0 = (None if plan.orientation is None
          else Rotation.from_quat(plan.orientation[0]).as_matrix())
    try:
        q_start = robot.ik(plan.position[0], r0)
    except UnreachableTargetError as exc:
        raise Fault("unreachable", f"the plan's first point {plan.position[0]} m is out of "
                     f"reach: {exc}", 0) from exc
    ratios = {}
    unreachable_at = None
    if settings.time_scaling:
        ratios.update(cartesian_ratios(plan.sample(settings.rate_hz), cartesian))
        if settings.joint_time_scaling:
            path = resolve_joint_path(plan, robot, q_start, robot.fk(q_start)[1])
            ratios.update(joint_ratios(path, lim.v_max, lim.a_max, lim.j_max))
            unreachable_at = path.unreachable_at
    scaling = time_scaling(ratios, settings.time_scaling_margin)
    reference = plan.sample(settings.rate_hz, scaling.factor)
    rotations = omega = None
    if reference.orientation is not None:
        rot = Rotation.from_quat(reference.orientation)
        rotations = rot.as_matrix()
        # Base-frame rotation over each period, as the QP's held command needs (0 at the end).
        omega = np.zeros((reference.n_steps, 3))
        omega[:-1] = (rot[1:] * rot[:-1].inv()).as_rotvec() / reference.dt
    unreachable_tick = (None if unreachable_at is None
                        else int(np.ceil(unreachable_at * scaling.factor / reference.dt)))
    return RunSetup(robot, reference, rotations, omega, q_start, cartesian, scaling,
                  unreachable_at, unreachable_tick)


__all__ = ["RunSetup", "prepare_run"]
