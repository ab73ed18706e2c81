"""Before the loop starts: one pipeline from the plan to the reference on the control grid.

``plan -> PlanCurve -> start configuration -> time scaling (Cartesian and joint peaks) ->
reference on the control grid`` (:func:`prepare_run`, returning a :class:`RunSetup`). The
plan is interpolated once; the time scaling and the reference evaluate that curve. Before any
of it, :func:`check_run_size` bounds what the run may cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from controllers.errors import UnreachableTargetError
from controllers.panda import PandaModel
from executor.errors import PlanError
from executor.faults import Fault
from executor.limits import CartesianLimits
from executor.plan import Plan
from executor.reference import PlanCurve, SampledPlan
from executor.runlog import RunRecorder
from executor.settings import ExecutorSettings
from executor.timescaling import (
    TimeScaling,
    cartesian_ratios,
    joint_ratios,
    resolve_joint_path,
    time_scaling,
)

# Time the final pose is held after coming to rest, at the end of finish and of stop (s).
HOLD_S = 0.1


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
    hold_rotation : numpy.ndarray, shape (3, 3)
        TCP orientation at ``q_start``, held when the plan has none.
    cartesian : CartesianLimits
    scaling : TimeScaling
    unreachable_at_s : float or None
        Plan time (s) from which IK finds no configuration.
    unreachable_tick : int or None
        The reference tick of that time, after time scaling.
    n_settle : int
        Ticks of the settle phase.
    capacity : int
        Most ticks the run can take (settle, plan, finish or stop, holds).
    """

    robot: PandaModel
    reference: SampledPlan
    rotations: np.ndarray | None
    omega: np.ndarray | None
    q_start: np.ndarray
    hold_rotation: np.ndarray
    cartesian: CartesianLimits
    scaling: TimeScaling
    unreachable_at_s: float | None
    unreachable_tick: int | None
    n_settle: int
    capacity: int


def run_capacity(executed_s: float, settings: ExecutorSettings) -> int:
    """Most ticks a run of ``executed_s`` seconds of (time-scaled) plan can record."""
    extra = settings.settle_s + max(settings.finish_s, settings.stop_s) + 2 * HOLD_S
    return int(math.ceil((executed_s + extra) * settings.rate_hz)) + 3


def check_run_size(plan: Plan, settings: ExecutorSettings, time_scale: float = 1.0) -> int:
    """The run's tick capacity, or a refusal before anything is sampled or allocated.

    Parameters
    ----------
    plan : Plan
    settings : ExecutorSettings
        ``max_plan_duration_s`` caps the plan's own duration, ``max_log_mb`` the log.
    time_scale : float
        Slow-down factor (the capacity grows with it).

    Returns
    -------
    int
        Ticks to allocate.

    Raises
    ------
    PlanError
        If the plan lasts longer than ``max_plan_duration_s`` or its log would exceed
        ``max_log_mb``; the message gives the numbers.
    """
    if plan.duration > settings.max_plan_duration_s:
        raise PlanError(f"{plan.source}: the plan lasts {plan.duration:.6g} s, longer than "
                        f"max_plan_duration_s = {settings.max_plan_duration_s:g} s; split it or "
                        "raise the cap")
    capacity = run_capacity(time_scale * plan.duration, settings)
    megabytes = capacity * RunRecorder.bytes_per_tick() / 1e6
    if megabytes > settings.max_log_mb:
        raise PlanError(f"{plan.source}: the run would record {capacity} ticks "
                        f"({megabytes:.0f} MB at {settings.rate_hz:g} Hz, time scaling "
                        f"{time_scale:.3g}), more than max_log_mb = {settings.max_log_mb:g} MB")
    return capacity


def cartesian_limits(settings: ExecutorSettings, robot: PandaModel) -> CartesianLimits:
    """The TCP limits of a run: the settings' where given, else the robot's."""
    lim = robot.limits
    return CartesianLimits(
        lim.cartesian_v_max if settings.cartesian_v_max is None else settings.cartesian_v_max,
        lim.cartesian_a_max if settings.cartesian_a_max is None else settings.cartesian_a_max,
        lim.cartesian_j_max if settings.cartesian_j_max is None else settings.cartesian_j_max,
    )


def start_configuration(curve: PlanCurve, robot: PandaModel) -> np.ndarray:
    """IK at the plan's first point (rad).

    Raises
    ------
    Fault
        ``unreachable`` if IK finds no configuration there.
    """
    r0 = curve.rotation(0.0)
    try:
        return robot.ik(curve.position(0.0), None if r0 is None else r0.as_matrix())
    except UnreachableTargetError as exc:
        raise Fault("unreachable", f"the plan's first point {curve.plan.position[0]} m is out "
                    f"of reach: {exc}", 0) from exc


def scale_time(own: SampledPlan, curve: PlanCurve, robot: PandaModel, q_start: np.ndarray,
               settings: ExecutorSettings, cartesian: CartesianLimits
               ) -> tuple[TimeScaling, float | None]:
    """The run's time scaling from the plan at its own timing, and where IK fails (s or None)."""
    ratios = cartesian_ratios(own, cartesian)
    unreachable_at = None
    if not settings.time_scaling:
        return TimeScaling(1.0, "off", {k: r for k, (r, _) in ratios.items()}), None
    if settings.joint_time_scaling:
        path = resolve_joint_path(curve, robot, q_start, robot.fk(q_start)[1])
        lim = robot.limits
        ratios.update(joint_ratios(path, lim.v_max, lim.a_max, lim.j_max))
        unreachable_at = path.unreachable_at
    return time_scaling(ratios, settings.time_scaling_margin), unreachable_at


def prepare_run(plan: Plan, settings: ExecutorSettings, robot: PandaModel) -> RunSetup:
    """Start configuration, time scaling and the reference on the control grid.

    Raises
    ------
    Fault
        ``unreachable`` if IK finds no configuration at the plan's first point.
    PlanError
        If the plan is too long (:func:`check_run_size`), before or after time scaling.
    """
    check_run_size(plan, settings)
    curve = PlanCurve(plan)
    cartesian = cartesian_limits(settings, robot)
    q_start = start_configuration(curve, robot)
    own = curve.sample(settings.rate_hz)
    scaling, unreachable_at = scale_time(own, curve, robot, q_start, settings, cartesian)
    capacity = check_run_size(plan, settings, scaling.factor)
    reference = own if scaling.factor == 1.0 else curve.sample(settings.rate_hz, scaling.factor)
    rotations = omega = None
    if reference.orientation is not None:
        rot = Rotation.from_quat(reference.orientation)
        rotations = rot.as_matrix()
        # Base-frame rotation over each period, as the QP's held command needs (0 at the end).
        omega = np.zeros((reference.n_steps, 3))
        omega[:-1] = (rot[1:] * rot[:-1].inv()).as_rotvec() / reference.dt
    unreachable_tick = (None if unreachable_at is None
                        else int(np.ceil(unreachable_at * scaling.factor / reference.dt)))
    return RunSetup(robot, reference, rotations, omega, q_start, robot.fk(q_start)[1],
                    cartesian, scaling, unreachable_at, unreachable_tick,
                    int(round(settings.settle_s * settings.rate_hz)), capacity)


__all__ = ["HOLD_S", "RunSetup", "cartesian_limits", "check_run_size", "prepare_run",
           "run_capacity", "scale_time", "start_configuration"]
