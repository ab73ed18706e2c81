"""Stateful differential-IK controller: one QP per control period, warm-started.

Each :meth:`DiffIKController.step` computes the TCP kinematics once, assembles the QP of
:mod:`controllers.qp` (frame task, posture task, singularity-aware damping; position limits with
braking, velocity limits, acceleration limits w.r.t. the previous command) and returns the joint
velocity command for the next period.
"""

from __future__ import annotations

import math
import operator
import time
from dataclasses import dataclass, fields

import numpy as np
import qpsolvers

from controllers.errors import InvalidConfigurationError
from controllers.limits import (
    AccelerationLimit,
    CartesianVelocityLimit,
    ConfigurationLimit,
    VelocityLimit,
)
from controllers.panda import Kinematics, PandaModel
from controllers.qp import (
    QPWorkspace,
    build_qp,
    check_solver,
    resolve_empty_bounds,
    solve_problem,
    solver_options,
)
from controllers.tasks import DampingTask, FrameTask, PostureTask


@dataclass
class IKSettings:
    """Configuration of :class:`DiffIKController`.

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
    cartesian_velocity_limit : bool
        Also bound the TCP translation speed by Franka's 1.7 m/s (six inequality rows).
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
    cartesian_velocity_limit: bool = False

    def __post_init__(self) -> None:
        check_solver(self.solver)
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("solver", "cartesian_velocity_limit"):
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
        if max(self.position_gain, self.orientation_gain) * self.dt >= 1:
            raise InvalidConfigurationError("feedback gains must stay below 1 / dt, else the "
                                            "discrete loop overshoots")


@dataclass(frozen=True)
class IKResult:
    """One control period's output.

    Attributes
    ----------
    dq : numpy.ndarray, shape (7,)
        Joint velocity command for the next period (rad/s).
    q_next : numpy.ndarray, shape (7,)
        ``q + dq dt`` (rad).
    solve_time_us : float
        Time spent in kinematics, QP assembly and solve (µs).
    position_error : float
        ``||target - fk(q)||`` before the step (m).
    status : str
        "ok".
    """

    dq: np.ndarray
    q_next: np.ndarray
    solve_time_us: float
    position_error: float
    status: str = "ok"


def _vector(x: object, n: int, name: str) -> np.ndarray:
    if not (type(x) is np.ndarray and x.dtype == np.float64):
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidConfigurationError(f"{name} must be numeric, got {x!r}") from exc
    if x.shape != (n,):
        raise InvalidConfigurationError(f"{name} must have shape ({n},), got {x.shape}")
    # NaN or +-inf anywhere makes the sum non-finite; on a few elements a Python sum is several
    # times cheaper than np.isfinite(x).all() (this runs every control period).
    if not math.isfinite(sum(x.tolist())):
        raise InvalidConfigurationError(f"{name} must be finite, got {x}")
    return x


def _rotation(R: object, name: str) -> np.ndarray:
    if not (type(R) is np.ndarray and R.dtype == np.float64):
        try:
            R = np.asarray(R, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidConfigurationError(f"{name} must be numeric, got {R!r}") from exc
    if R.shape != (3, 3):
        raise InvalidConfigurationError(f"{name} must be a finite (3, 3) rotation matrix")
    # Nine Python floats: the checks below cost a few numpy calls' worth in total (this runs
    # every control period when the orientation is tracked).
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    if not math.isfinite(a + b + c + d + e + f + g + h + i):
        raise InvalidConfigurationError(f"{name} must be a finite (3, 3) rotation matrix")
    # max |R R^T - I| over the six distinct entries of the symmetric residual.
    err = max(abs(a * a + b * b + c * c - 1.0), abs(d * d + e * e + f * f - 1.0),
              abs(g * g + h * h + i * i - 1.0), abs(a * d + b * e + c * f),
              abs(a * g + b * h + c * i), abs(d * g + e * h + f * i))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) if err < 1e-6 else -1.0
    if not det > 0:
        raise InvalidConfigurationError(f"{name} is not a rotation matrix (|R R^T - I| = "
                                        f"{err:.2g}, det {det:.3g})")
    return R


class DiffIKController:
    """Differential inverse kinematics of the Panda's TCP by one QP per control period.

    Parameters
    ----------
    robot : PandaModel
    settings : IKSettings, optional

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
        self._dq_prev = np.zeros(n)
        self._warm: np.ndarray | None = None
        self._hold_rotation: np.ndarray | None = None
        self._options = solver_options(s.solver, s.solver_tolerance)
        # DAQP is an active-set method started from an empty working set, which is the optimal
        # one while no bound is active (most periods). Its warm start (primal_start) runs an
        # extra phase that recovers an active set from the guess: measured on the bench's
        # tracking loop it made the DAQP call ~5 µs slower (median, 22 -> 27 µs) and never
        # faster, so DAQP solves cold. OSQP and ProxQP (iterative) start from the previous
        # command.
        self._use_warm_start = s.solver != "daqp"
        # The objective and bounds of the default tasks and limits are assembled by _assemble
        # (the same sums as build_qp, with fewer small-array operations); lists edited by the
        # user fall back to the generic build_qp.
        self._fused_tasks = list(self.tasks)
        self._fused_limits = list(self.limits)
        self._g = np.zeros(n)
        self._joint_names = robot.joint_names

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
        q = _vector(q, n, "q").copy()
        dq = np.zeros(n) if dq is None else _vector(dq, n, "dq").copy()
        self._dq_prev[:] = dq
        self._warm = None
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
        q = _vector(q, n, "q")
        p_ref = _vector(target_position, 3, "target_position")
        v_ref = None if target_velocity is None else _vector(target_velocity, 3,
                                                             "target_velocity")
        R_ref = (self._hold_rotation if target_rotation is None
                 else _rotation(target_rotation, "target_rotation"))
        w_ref = (None if target_angular_velocity is None
                 else _vector(target_angular_velocity, 3, "target_angular_velocity"))
        s = self.settings
        dt = s.dt
        kin = self.robot.compute_kinematics(q, out=self._kin)
        self.frame_task.set_target(p_ref, R_ref, v_ref, w_ref)
        if self.tasks == self._fused_tasks and self.limits == self._fused_limits:
            problem = self._assemble(kin, dt)
        else:
            problem = build_qp(kin, self.tasks, self.limits, self._dq_prev, dt,
                               row_limits=self.row_limits, workspace=self.workspace,
                               joint_names=self._joint_names)
        dq = solve_problem(problem, s.solver, initvals=self._warm, tolerance=s.solver_tolerance,
                           options=self._options)
        self._dq_prev[:] = dq
        if self._use_warm_start:
            self._warm = self._dq_prev
        q_next = dq * dt
        q_next += q
        elapsed = 1e6 * (time.perf_counter() - t0)
        return IKResult(dq=dq, q_next=q_next, solve_time_us=elapsed,
                        position_error=self.frame_task.position_error)

    def _assemble(self, kin: Kinematics, dt: float) -> qpsolvers.Problem:
        """The QP of :func:`~controllers.qp.build_qp` for the default tasks and limits.

        Same terms, arranged for few operations: the frame task writes ``H = J^T J`` and
        ``g = J^T xi`` (no zeroing, no accumulation), posture and damping are multiples of the
        identity added to the diagonal in one go, and the velocity and acceleration bounds are
        computed together. tests/test_diffik.py checks it against build_qp.
        """
        ws = self.workspace
        self.frame_task.normal_equations(kin, ws.H, self._g)
        posture = self.posture_task
        ws.H_diagonal += posture.weight + self.damping_task.update(kin.jacobian)
        np.subtract(posture.gradient(kin.q), self._g, out=ws.c)
        position, velocity, acceleration = self._fused_limits
        dq_prev, lb, ub = self._dq_prev, ws.lb, ws.ub
        step = acceleration.max_change(dt)
        np.add(dq_prev, step, out=ub)
        np.minimum(ub, velocity.v_max, out=ub)
        np.subtract(dq_prev, step, out=lb)
        np.maximum(lb, velocity.v_min, out=lb)
        position.bounds(kin.q, dq_prev, dt, lb, ub)
        if any(map(operator.gt, lb.tolist(), ub.tolist())):
            resolve_empty_bounds(ws, kin.q, dq_prev, dt, self.limits, self._joint_names)
        row = 0
        for rl in self.row_limits:
            rl.inequalities(kin, ws.G[row:row + rl.n_rows], ws.h[row:row + rl.n_rows])
            row += rl.n_rows
        return ws.problem
