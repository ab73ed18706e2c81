"""Stateful differential-IK controller: one QP per control period.

Each :meth:`DiffIKController.step` computes the TCP kinematics once, assembles the QP of
:mod:`controllers.qp` (frame task, posture task, singularity-aware damping; position limits with
braking, velocity limits, acceleration limits w.r.t. the previous command) and returns the joint
velocity command for the next period. When no limit is active at the unconstrained optimum
(most periods while tracking) that optimum is the command and the solver is skipped
(IKSettings.unconstrained_shortcut). OSQP and ProxQP are warm-started from the previous
command; DAQP is not, because its warm start made it slower (see DiffIKController).
"""

from __future__ import annotations

import operator
import time

import numpy as np
import qpsolvers

from controllers.errors import InvalidConfigurationError
from controllers.kinematics import Kinematics
from controllers.limits import (
    AccelerationLimit,
    CartesianVelocityLimit,
    ConfigurationLimit,
    VelocityLimit,
)
from controllers.panda import PandaModel
from controllers.qp import QPWorkspace, build_qp, resolve_empty_bounds
from controllers.result import IKResult, _ik_result
from controllers.settings import IKSettings
from controllers.solvers import solve_problem, solver_options, unconstrained_solution
from controllers.tasks import DampingTask, FrameTask, PostureTask
from controllers.validation import as_finite_vector, as_rotation_matrix


class DiffIKController:
    """Differential inverse kinematics of the Panda's TCP by one QP per control period.

    Parameters
    ----------
    robot : PandaModel
    settings : IKSettings, optional

    Attributes
    ----------
    n_steps : int
        Commands computed since the last :meth:`reset`.
    n_shortcut : int
        How many of them were the unconstrained minimizer, the solver skipped because no
        constraint was active (see ``IKSettings.unconstrained_shortcut``); the others were
        solved by ``IKSettings.solver``.

    Notes
    -----
    Call :meth:`reset` before the first :meth:`step`: it sets the previous command used by the
    acceleration limits, the held orientation and the posture reference.
    """

    def __init__(self, robot: PandaModel, settings: IKSettings | None = None) -> None:
        self.robot = robot
        self.settings = IKSettings() if settings is None else settings
        s, lim, n = self.settings, robot.limits, robot.nq
        a_max = s.acceleration_scale * lim.a_max
        self.frame_task = FrameTask(1.0, s.orientation_weight, s.position_gain,
                                    s.orientation_gain, s.position_deceleration,
                                    s.orientation_deceleration)
        self.posture_task = PostureTask(robot.q_neutral, s.posture_weight, s.posture_gain)
        self.damping_task = DampingTask(s.damping, s.singular_damping,
                                        s.manipulability_threshold)
        self.tasks = [self.frame_task, self.posture_task, self.damping_task]
        v_max = s.velocity_scale * lim.v_max
        self.limits = [ConfigurationLimit(lim.q_min, lim.q_max, s.braking_fraction * a_max,
                                          v_cap=v_max),
                       VelocityLimit(v_max),
                       AccelerationLimit(a_max)]
        self.row_limits = ([CartesianVelocityLimit(lim.cartesian_v_max)]
                           if s.cartesian_velocity_limit else [])
        self.workspace = QPWorkspace(n, sum(r.n_rows for r in self.row_limits))
        self._kin = Kinematics(np.zeros(n), np.zeros(3), np.eye(3), np.zeros((6, n)))
        self._n_rows = self.workspace.n_rows
        # The previous command twice, [v_prev; v_prev], for the bounds of both sides at once.
        self._dq_prev2 = np.zeros((2, n))
        self._dq_prev2_flat = self._dq_prev2.reshape(-1)
        self._dq_prev = self._dq_prev2[0]
        self._warm: np.ndarray | None = None
        self._hold_rotation: np.ndarray | None = None
        self._options = solver_options(s.solver, s.solver_tolerance)
        self._options_tolerance = s.solver_tolerance
        self._solver = s.solver
        # DAQP is an active-set method started from an empty working set, which is the optimal
        # one while no bound is active (most periods); given a primal start it first runs a
        # phase that recovers an active set from the guess. On the bench's tracking circle the
        # same QPs solved through qpsolvers took 35 µs warm-started from the previous command
        # against 30-31 µs cold (medians of 6000, identical solutions), so DAQP solves cold.
        # OSQP and ProxQP (iterative) start from the previous command.
        self._use_warm_start = s.solver != "daqp"
        # The default tasks and limits are assembled by _assemble, which computes the same QP
        # as build_qp with fewer small-array operations; lists edited after construction fall
        # back to build_qp.
        self._fused_tasks = list(self.tasks)
        self._fused_limits = list(self.limits)
        self._g = np.zeros(n)
        self._eye = np.eye(n)
        self._mu_eye = np.zeros((n, n))
        self._mu = 0.0
        self._position_limit = self.limits[0]
        self._bounds_dt: float | None = None
        # Whether the previous command is known to lie within the velocity bounds widened by
        # a_max dt, which rules out crossed velocity/acceleration bounds (see _assemble): true
        # after a solve of the default QP, false after reset(q, dq) with an arbitrary dq.
        self._previous_in_box = self._solution_in_box = False
        self._joint_names = robot.joint_names
        self._shortcut = s.unconstrained_shortcut
        self.n_steps = self.n_shortcut = 0

    @property
    def previous_command(self) -> np.ndarray:
        """The last velocity command (rad/s), shape (7,) (a copy)."""
        return self._dq_prev.copy()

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
        self._dq_prev2[...] = dq
        self._previous_in_box = False
        self._warm = None
        self.n_steps = self.n_shortcut = 0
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
        if self._hold_rotation is None:
            raise InvalidConfigurationError("call reset(q) before step()")
        n = self.robot.nq
        q = as_finite_vector(q, n, "q")
        p_ref = as_finite_vector(target_position, 3, "target_position")
        v_ref = None if target_velocity is None else as_finite_vector(target_velocity, 3,
                                                             "target_velocity")
        R_ref = (self._hold_rotation if target_rotation is None
                 else as_rotation_matrix(target_rotation, "target_rotation"))
        w_ref = (None if target_angular_velocity is None
                 else as_finite_vector(target_angular_velocity, 3, "target_angular_velocity"))
        dt = self.settings.dt
        kin = self.robot.compute_kinematics(q, self._kin)
        self.frame_task.set_target(p_ref, R_ref, v_ref, w_ref)
        fused = self.tasks == self._fused_tasks and self.limits == self._fused_limits
        if fused:
            problem = self._assemble(kin, dt)
        else:
            problem = build_qp(kin, self.tasks, self.limits, self._dq_prev, dt,
                               row_limits=self.row_limits, workspace=self.workspace,
                               joint_names=self._joint_names)
        # mu > 0 makes H positive definite, so an unconstrained minimizer within every bound
        # is the QP's optimum (IKSettings.unconstrained_shortcut).
        dq = (unconstrained_solution(problem) if fused and self._shortcut and self._mu > 0
              else None)
        if dq is None:
            # Solver and options are those of construction (the options depend on the solver).
            dq = solve_problem(problem, self._solver, self._warm, self._options_tolerance,
                               self._options)
        else:
            self.n_shortcut += 1
        self.n_steps += 1
        self._dq_prev2[...] = dq
        self._previous_in_box = fused and self._solution_in_box
        if self._use_warm_start:
            self._warm = self._dq_prev
        q_next = dq * dt
        q_next += q
        return _ik_result(dq, q_next, 1e6 * (time.perf_counter() - t0),
                          self.frame_task.position_error)

    def _prepare_bounds(self, dt: float) -> None:
        _, velocity, acceleration = self._fused_limits
        step = acceleration.max_change(dt)
        inf = np.full(step.size, np.inf)
        # Layout of QPWorkspace.bounds: [ub; lb].
        self._bound_step = np.concatenate([step, -step])
        self._bound_hi = np.concatenate([velocity.v_max, inf])
        self._bound_lo = np.concatenate([-inf, velocity.v_min])
        # A solution lies within [-v_max, v_max] (the position bounds only tighten it) up to
        # the solver's primal tolerance; if that is well below a_max dt, the next period's
        # velocity and acceleration bounds cannot cross.
        self._solution_in_box = float(step.min()) > 10.0 * self._options_tolerance
        self._previous_in_box = False
        self._bounds_dt = dt

    def _assemble(self, kin: Kinematics, dt: float) -> qpsolvers.Problem:
        """The QP of :func:`~controllers.qp.build_qp` for the default tasks and limits.

        Same terms, arranged for few operations (at n = 7 each numpy call costs more than its
        arithmetic): the frame task writes ``H = J^T J`` and ``g = J^T xi`` (no zeroing, no
        accumulation), posture and damping, multiples of the identity, are added as one
        cached ``mu I``, the velocity and acceleration bounds of both sides are computed on the
        stacked ``[ub; lb]``, and the test for crossed bounds runs only where they can cross.
        tests/test_diffik.py checks the result against build_qp.
        """
        ws = self.workspace
        posture = self.posture_task
        self.frame_task.normal_equations(kin, ws.H, self._g)
        mu = posture.weight + self.damping_task.update(kin.jacobian)
        if mu != self._mu:  # mu I changes only near singularities
            np.multiply(self._eye, mu, out=self._mu_eye)
            self._mu = mu
        # Adding the whole (n, n) mu I is cheaper than a strided add to the diagonal.
        np.add(ws.H, self._mu_eye, out=ws.H)
        np.subtract(posture.gradient(kin.q), self._g, out=ws.c)
        if dt != self._bounds_dt:
            self._prepare_bounds(dt)
        # [ub; lb] = [min(v_prev + a dt, v_max); max(v_prev - a dt, -v_max)]
        bounds = np.add(self._dq_prev2_flat, self._bound_step, out=ws.bounds)
        np.minimum(bounds, self._bound_hi, out=bounds)
        np.maximum(bounds, self._bound_lo, out=bounds)
        # Only near a position limit, or after a reset to an arbitrary velocity, can the
        # bounds cross (ub = min(v_prev + a dt, v_max) < lb = max(v_prev - a dt, -v_max) needs
        # |v_prev| > v_max + a dt otherwise).
        position = self._position_limit
        near_limit = position.active(kin.q, dt)
        if near_limit:
            position.bounds(kin.q, self._dq_prev, dt, ws.lb, ws.ub)
        if ((near_limit or not self._previous_in_box)
                and any(map(operator.gt, ws.lb.tolist(), ws.ub.tolist()))):
            resolve_empty_bounds(ws, kin.q, self._dq_prev, dt, self.limits, self._joint_names)
        row = 0
        for rl in self.row_limits:
            rl.inequalities(kin, ws.G[row:row + rl.n_rows], ws.h[row:row + rl.n_rows])
            row += rl.n_rows
        return ws.problem
