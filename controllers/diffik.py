"""Stateful differential-IK controller: one QP per control period.

:class:`DiffIKController` is the plain form, the one to read: each :meth:`~DiffIKController.step`
computes the TCP kinematics once, sums its task and limit objects into the QP with
:func:`controllers.qp.build_qp` (frame task, posture task, singularity-aware damping; position
limits with braking, velocity limits, acceleration limits w.r.t. the previous command) and solves
it with :func:`controllers.solvers.solve_problem`. The same QP assembled in fused form, with an
exact solver-free shortcut, is :class:`controllers.diffik_fused.FusedDiffIKController`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from controllers.errors import InvalidConfigurationError
from controllers.kinematics import Kinematics
from controllers.limits import (
    AccelerationLimit,
    BoundLimit,
    CartesianVelocityLimit,
    ConfigurationLimit,
    RowLimit,
    VelocityLimit,
)
from controllers.panda import PandaModel
from controllers.qp import QPWorkspace, build_qp
from controllers.result import IKResult
from controllers.settings import IKSettings
from controllers.solvers import solve_problem, solver_options
from controllers.tasks import DampingTask, FrameTask, PostureTask, Task
from controllers.validation import as_finite_vector, as_rotation_matrix


def default_tasks(robot: PandaModel, settings: IKSettings
                  ) -> tuple[FrameTask, PostureTask, DampingTask]:
    """The controller's objective: TCP frame task, posture task, singularity-aware damping."""
    s = settings
    return (FrameTask(position_weight=1.0, orientation_weight=s.orientation_weight,
                      position_gain=s.position_gain, orientation_gain=s.orientation_gain,
                      position_deceleration=s.position_deceleration,
                      orientation_deceleration=s.orientation_deceleration),
            PostureTask(target=robot.q_neutral, weight=s.posture_weight, gain=s.posture_gain),
            DampingTask(damping=s.damping, singular_damping=s.singular_damping,
                        manipulability_threshold=s.manipulability_threshold))


def default_limits(robot: PandaModel, settings: IKSettings
                   ) -> tuple[list[BoundLimit], list[RowLimit]]:
    """The controller's constraints: position (with braking), velocity and acceleration bounds,
    plus the TCP speed rows if ``settings.cartesian_velocity_limit``."""
    s, lim = settings, robot.limits
    a_max = s.acceleration_scale * lim.a_max
    v_max = s.velocity_scale * lim.v_max
    bounds: list[BoundLimit] = [
        ConfigurationLimit(q_min=lim.q_min + s.position_margin,
                           q_max=lim.q_max - s.position_margin,
                           a_max=s.braking_fraction * a_max, v_cap=v_max),
        VelocityLimit(v_max=v_max),
        AccelerationLimit(a_max=a_max),
    ]
    rows: list[RowLimit] = ([CartesianVelocityLimit(v_max=lim.cartesian_v_max)]
                            if s.cartesian_velocity_limit else [])
    return bounds, rows


class DiffIKController:
    """Differential inverse kinematics of the Panda's TCP by one QP per control period.

    Parameters
    ----------
    robot : PandaModel
    settings : IKSettings, optional

    Attributes
    ----------
    frame_task, posture_task, damping_task : FrameTask, PostureTask, DampingTask
        The objective's terms, also listed in :attr:`tasks`.
    tasks : list of Task
    limits : list of BoundLimit
        Box-bound limits; :attr:`row_limits` the inequality rows.
    n_steps : int
        Commands computed since the last :meth:`reset`.
    uses_fast_path : bool
        False: every period is assembled by :func:`~controllers.qp.build_qp` and solved.

    Notes
    -----
    Call :meth:`reset` before the first :meth:`step`: it sets the previous command used by the
    acceleration limits, the held orientation and the posture reference. The task and limit
    lists may be edited between steps.
    """

    uses_fast_path = False

    def __init__(self, robot: PandaModel, settings: IKSettings | None = None) -> None:
        self.robot = robot
        self.settings = IKSettings() if settings is None else settings
        self.frame_task, self.posture_task, self.damping_task = default_tasks(robot,
                                                                              self.settings)
        self.tasks: list[Task] = [self.frame_task, self.posture_task, self.damping_task]
        self.limits, self.row_limits = default_limits(robot, self.settings)
        self.workspace = QPWorkspace(robot.nq, sum(r.n_rows for r in self.row_limits))
        self._kin = Kinematics(np.zeros(robot.nq), np.zeros(3), np.eye(3),
                               np.zeros((6, robot.nq)))
        self._options = solver_options(self.settings.solver, self.settings.solver_tolerance)
        # OSQP and ProxQP (iterative) start from the previous command; DAQP solves cold (see
        # controllers.diffik_fused for the measurement).
        self._use_warm_start = self.settings.solver != "daqp"
        self._dq_prev = np.zeros(robot.nq)
        self._warm: np.ndarray | None = None
        self._hold_rotation: np.ndarray | None = None
        self.n_steps = 0

    @property
    def previous_command(self) -> np.ndarray:
        """The last velocity command (rad/s), shape (7,) (a copy)."""
        return self._dq_prev.copy()

    @property
    def hold_rotation(self) -> np.ndarray | None:
        """TCP orientation held when :meth:`step` gets no target rotation (None before reset)."""
        return self._hold_rotation

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """Start a new motion at ``q``.

        Parameters
        ----------
        q : numpy.ndarray, shape (7,)
            Current configuration (rad); also the posture reference, and its TCP orientation
            is the one held when :meth:`step` gets no target rotation.
        dq : numpy.ndarray, shape (7,), optional
            Current joint velocity (rad/s), taken as the previous command; default zero.
        """
        n = self.robot.nq
        q = as_finite_vector(q, n, "q").copy()
        dq = np.zeros(n) if dq is None else as_finite_vector(dq, n, "dq").copy()
        self._remember(dq)
        self._warm = None
        self.n_steps = 0
        self.posture_task.target[:] = q
        self._hold_rotation = self.robot.fk(q)[1]

    def step(self, q: np.ndarray, target_position: np.ndarray,
             target_velocity: np.ndarray | None = None,
             target_rotation: np.ndarray | None = None,
             target_angular_velocity: np.ndarray | None = None) -> IKResult:
        """Joint velocity command for the next period.

        Parameters
        ----------
        q : numpy.ndarray, shape (7,)
            Measured configuration (rad).
        target_position : numpy.ndarray, shape (3,)
            Reference TCP position in the base frame (m).
        target_velocity : numpy.ndarray, shape (3,), optional
            Reference TCP velocity (m/s), feedforward; default zero.
        target_rotation : numpy.ndarray, shape (3, 3), optional
            Reference TCP orientation; default the orientation at :meth:`reset`.
        target_angular_velocity : numpy.ndarray, shape (3,), optional
            Reference TCP angular velocity (rad/s), feedforward; default zero.

        Returns
        -------
        IKResult

        Raises
        ------
        InvalidConfigurationError
            On malformed inputs, or if :meth:`reset` was not called.
        QPInfeasibleError
            If the limits admit no command (the message names the joint).
        QPError
            If the solver fails.
        """
        t0 = time.perf_counter()
        kin = self._set_targets(q, target_position, target_velocity, target_rotation,
                                target_angular_velocity)
        problem = build_qp(kin, self.tasks, self.limits, self._dq_prev, self.settings.dt,
                           row_limits=self.row_limits, workspace=self.workspace,
                           joint_names=self.robot.joint_names)
        dq = solve_problem(problem, self.settings.solver, self._warm,
                           self.settings.solver_tolerance, self._options)
        return self._result(kin.q, dq, t0)

    def command(self, q: Sequence[float], target_position: Sequence[float],
                target_velocity: Sequence[float] | None = None,
                target_rotation: np.ndarray | None = None,
                target_angular_velocity: Sequence[float] | None = None
                ) -> tuple[list[float], list[float], float]:
        """:meth:`step` on lists of floats, for the control loop (which works on lists).

        Same parameters as :meth:`step` (``q`` seven floats, the target's position and
        velocities three each; the rotation an array), same errors.

        Returns
        -------
        q_next : list of float
            ``q + dq dt`` (rad).
        dq : list of float
            The velocity command (rad/s).
        solve_time_us : float
            As :attr:`IKResult.solve_time_us` (µs).
        """
        res = self.step(np.array(q, dtype=float), np.array(target_position, dtype=float),
                        None if target_velocity is None else np.array(target_velocity, float),
                        target_rotation,
                        None if target_angular_velocity is None
                        else np.array(target_angular_velocity, float))
        return res.q_next.tolist(), res.dq.tolist(), res.solve_time_us

    def _set_targets(self, q: np.ndarray, target_position: np.ndarray,
                     target_velocity: np.ndarray | None, target_rotation: np.ndarray | None,
                     target_angular_velocity: np.ndarray | None) -> Kinematics:
        """Validate the inputs, compute the kinematics at ``q`` and set the frame task."""
        if self._hold_rotation is None:
            raise InvalidConfigurationError("call reset(q) before step()")
        n = self.robot.nq
        q = as_finite_vector(q, n, "q")
        p_ref = as_finite_vector(target_position, 3, "target_position")
        v_ref = (None if target_velocity is None
                 else as_finite_vector(target_velocity, 3, "target_velocity"))
        R_ref = (self._hold_rotation if target_rotation is None
                 else as_rotation_matrix(target_rotation, "target_rotation"))
        w_ref = (None if target_angular_velocity is None
                 else as_finite_vector(target_angular_velocity, 3, "target_angular_velocity"))
        kin = self.robot.compute_kinematics(q, self._kin)
        self.frame_task.set_target(p_ref, R_ref, v_ref, w_ref)
        return kin

    def _remember(self, dq: np.ndarray) -> None:
        self._dq_prev[...] = dq

    def _result(self, q: np.ndarray, dq: np.ndarray, t0: float) -> IKResult:
        """Remember ``dq`` as the previous command and package the period's output."""
        self.n_steps += 1
        self._remember(dq)
        if self._use_warm_start:
            self._warm = self._dq_prev
        q_next = dq * self.settings.dt
        q_next += q
        return IKResult.of(dq, q_next, 1e6 * (time.perf_counter() - t0),
                           self.frame_task.position_error)


__all__ = ["DiffIKController", "default_limits", "default_tasks"]
