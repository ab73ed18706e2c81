"""The differential-IK controller's fast path: the same QP, fused, and an exact shortcut.

:class:`FusedDiffIKController` computes exactly the QP of
:class:`~controllers.diffik.DiffIKController` for its default tasks and limits with fewer
small-array operations (at n = 7 a numpy call costs more than its arithmetic), and skips the
solver when no constraint is active at the unconstrained optimum
(``IKSettings.unconstrained_shortcut``). Edited task or limit lists fall back to the plain
assembly; :attr:`~FusedDiffIKController.uses_fast_path` says which one runs.
tests/test_diffik.py checks the fused QP against :func:`controllers.qp.build_qp` and the
commands of both controllers against each other.

DAQP solves cold here too: it is an active-set method started from an empty working set, which
is the optimal one while no bound is active (most periods); given a primal start it first runs
a phase that recovers an active set from the guess. On the bench's tracking circle the same QPs
took 35 µs warm-started from the previous command against 30-31 µs cold (medians of 6000,
identical solutions).
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Sequence

import numpy as np
import qpsolvers
import scipy.linalg.lapack

from controllers.diffik import DiffIKController
from controllers.kinematics import Kinematics
from controllers.panda import PandaModel
from controllers.qp import build_qp, resolve_empty_bounds
from controllers.result import IKResult
from controllers.settings import IKSettings
from controllers.solvers import solve_problem, unconstrained_solution
from controllers.validation import as_rotation_matrix

_array = np.array
_dposv = scipy.linalg.lapack.dposv
_isfinite = math.isfinite
_perf_counter = time.perf_counter


class FusedDiffIKController(DiffIKController):
    """:class:`~controllers.diffik.DiffIKController` with a fused QP and a solver shortcut.

    Same parameters, results and errors as the plain controller.

    Attributes
    ----------
    n_shortcut : int
        Commands since the last :meth:`reset` that were the unconstrained minimizer, the
        solver skipped because no constraint was active.
    uses_fast_path : bool
        True while :attr:`tasks` and :attr:`limits` are the lists built at construction.
    """

    def __init__(self, robot: PandaModel, settings: IKSettings | None = None) -> None:
        super().__init__(robot, settings)
        n = robot.nq
        self._fused_tasks = list(self.tasks)
        self._fused_limits = list(self.limits)
        # The previous command twice, [v_prev; v_prev], for the bounds of both sides at once;
        # the plain controller's _dq_prev becomes a view of its first half.
        self._dq_prev2 = np.zeros((2, n))
        self._dq_prev2_flat = self._dq_prev2.reshape(-1)
        self._dq_prev = self._dq_prev2[0]
        self._g = np.zeros(n)
        self._eye = np.eye(n)
        self._mu_eye = np.zeros((n, n))
        self._mu = 0.0
        self._bounds_dt: float | None = None
        # Whether the previous command is known to lie within the velocity bounds widened by
        # a_max dt, which rules out crossed velocity/acceleration bounds (see assemble): true
        # after a solve of the default QP, false after reset(q, dq) with an arbitrary dq.
        self._previous_in_box = self._solution_in_box = False
        self._shortcut = self.settings.unconstrained_shortcut
        self._previous = [0.0] * n  # the previous command as floats (command's bounds)
        # command's path needs the shortcut and no rows (checked once: the row list is fixed).
        self._lean_ready = self._shortcut and not self.row_limits
        self.n_shortcut = 0

    @property
    def uses_fast_path(self) -> bool:  # type: ignore[override]
        """True while the default task and limit lists are in place (they may be edited)."""
        return self.tasks == self._fused_tasks and self.limits == self._fused_limits

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """As :meth:`DiffIKController.reset`; also zeroes :attr:`n_shortcut`."""
        super().reset(q, dq)
        self._previous_in_box = False
        self.n_shortcut = 0

    def step(self, q: np.ndarray, target_position: np.ndarray,
             target_velocity: np.ndarray | None = None,
             target_rotation: np.ndarray | None = None,
             target_angular_velocity: np.ndarray | None = None) -> IKResult:
        """As :meth:`DiffIKController.step`, through the fused QP when :attr:`uses_fast_path`."""
        t0 = time.perf_counter()
        kin = self._set_targets(q, target_position, target_velocity, target_rotation,
                                target_angular_velocity)
        dt = self.settings.dt
        fused = self.uses_fast_path
        if fused:
            problem = self.assemble(kin, dt)
        else:
            problem = build_qp(kin, self.tasks, self.limits, self._dq_prev, dt,
                               row_limits=self.row_limits, workspace=self.workspace,
                               joint_names=self.robot.joint_names)
        # mu > 0 makes H positive definite, so an unconstrained minimizer within every bound
        # is the QP's optimum (IKSettings.unconstrained_shortcut).
        dq = (unconstrained_solution(problem) if fused and self._shortcut and self._mu > 0
              else None)
        if dq is None:
            dq = solve_problem(problem, self.settings.solver, self._warm,
                               self.settings.solver_tolerance, self._options)
        else:
            self.n_shortcut += 1
        self._previous_in_box = fused and self._solution_in_box
        return self._result(kin.q, dq, t0)

    def command(self, q: Sequence[float], target_position: Sequence[float],
                target_velocity: Sequence[float] | None = None,
                target_rotation: np.ndarray | None = None,
                target_angular_velocity: Sequence[float] | None = None
                ) -> tuple[list[float], list[float], float]:
        """:meth:`DiffIKController.command`: :meth:`step` on lists, bit for bit.

        The loop's tick when the shortcut applies, on the lists it holds: the inputs are
        checked by one finite sum (not converted to arrays), the objective is the one
        :meth:`assemble` writes, with the posture gradient and ``c`` on floats (the same
        operations), and the velocity and acceleration bounds and the test of the
        unconstrained minimizer against them run on floats; only ``q`` becomes an array (for
        Pinocchio) and ``c`` (for LAPACK). Anything else (edited tasks or limits, rows, a
        joint near its position limit, bounds that may cross, a minimizer outside them, bad
        input) goes through :meth:`step`, which recomputes the period from scratch.
        """
        t0 = _perf_counter()
        dt = self.settings.dt
        if dt != self._bounds_dt:
            self._prepare_bounds(dt)
        v, w = target_velocity, target_angular_velocity
        if not (self._lean_ready and len(q) == len(self._bound_lists[0])
                and len(target_position) == 3 and (v is None or len(v) == 3)
                and (w is None or len(w) == 3) and self._hold_rotation is not None
                and _isfinite(sum(q) + sum(target_position) + (0.0 if v is None else sum(v))
                              + (0.0 if w is None else sum(w)))
                and self.uses_fast_path
                and not self._fused_limits[0].active_at(q, dt)):
            return super().command(q, target_position, v, target_rotation, w)
        step, v_max, v_min = self._bound_lists
        previous = self._previous
        if not self._previous_in_box and any(
                max(p - s, lo) > min(p + s, hi)
                for p, s, hi, lo in zip(previous, step, v_max, v_min, strict=False)):
            return super().command(q, target_position, v, target_rotation, w)
        R_ref = (self._hold_rotation if target_rotation is None
                 else as_rotation_matrix(target_rotation, "target_rotation"))
        q_arr = _array(q)
        kin = self.robot.compute_kinematics(q_arr, self._kin)
        ws, posture = self.workspace, self.posture_task
        xi = self.frame_task.twist_to(kin, target_position, R_ref, v, w)
        self.frame_task.normal_equations(kin, ws.H, self._g, xi)
        mu = posture.weight + self.damping_task.update(kin.jacobian)
        if mu != self._mu:
            np.multiply(self._eye, mu, out=self._mu_eye)
            self._mu = mu
        np.add(ws.H, self._mu_eye, out=ws.H)
        # PostureTask.gradient, then c = gradient - g, element by element.
        gw = posture.gain * posture.weight
        ws.c[:] = [(qj - tj) * gw - gj
                   for qj, tj, gj in zip(q, posture.target.tolist(), self._g.tolist(),
                                         strict=False)]
        # unconstrained_solution, with the bounds of assemble on floats: ub = min(v_prev +
        # a dt, v_max), lb = max(v_prev - a dt, -v_max).
        dq = None
        if mu > 0:  # H positive definite, as step's shortcut requires
            _, x, info = _dposv(ws.H.T, ws.c)
        if mu > 0 and info == 0:
            np.negative(x, out=x)
            dq = x.tolist()
            if _isfinite(sum(dq)):
                # A loop, not all() over a generator: one frame less per joint (1 kHz). On
                # finite floats max(p - s, lo) <= x <= min(p + s, hi) is the four comparisons,
                # without the eight calls of max and min.
                for xj, p, s, hi, lo in zip(dq, previous, step, v_max, v_min, strict=False):
                    if not (lo <= xj <= hi and p - s <= xj <= p + s):
                        dq = None
                        break
            else:
                dq = None
        if dq is None:
            return super().command(q, target_position, v, target_rotation, w)
        self.n_shortcut += 1
        self._previous_in_box = self._solution_in_box
        self.n_steps += 1
        self._dq_prev2[...] = x
        self._previous = dq
        if self._use_warm_start:
            self._warm = self._dq_prev
        q_next = [xj * dt + qj for xj, qj in zip(dq, q, strict=False)]
        return q_next, dq, 1e6 * (_perf_counter() - t0)

    def _remember(self, dq: np.ndarray) -> None:
        self._dq_prev2[...] = dq
        self._previous = self._dq_prev2[0].tolist()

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
        self._solution_in_box = float(step.min()) > 10.0 * self.settings.solver_tolerance
        # The same bounds on floats, for command.
        self._bound_lists = (step.tolist(), velocity.v_max.tolist(), velocity.v_min.tolist())
        self._previous_in_box = False
        self._bounds_dt = dt

    def assemble(self, kin: Kinematics, dt: float) -> qpsolvers.Problem:
        """The QP of :func:`~controllers.qp.build_qp` for the default tasks and limits.

        Same terms, arranged for few operations: the frame task writes ``H = J^T J`` and
        ``g = J^T xi`` (no zeroing, no accumulation), posture and damping, multiples of the
        identity, are added as one cached ``mu I``, the velocity and acceleration bounds of
        both sides are computed on the stacked ``[ub; lb]``, and the test for crossed bounds
        runs only where they can cross. The frame task's target must be set.

        Parameters
        ----------
        kin : Kinematics
            At the measured configuration.
        dt : float
            Control period (s).

        Returns
        -------
        qpsolvers.Problem
            Backed by :attr:`workspace`.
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
        position = self._fused_limits[0]
        near_limit = position.active(kin.q, dt)
        if near_limit:
            position.bounds(kin.q, self._dq_prev, dt, ws.lb, ws.ub)
        if ((near_limit or not self._previous_in_box)
                and any(map(operator.gt, ws.lb.tolist(), ws.ub.tolist()))):
            resolve_empty_bounds(ws, kin.q, self._dq_prev, dt, self.limits,
                                 self.robot.joint_names)
        row = 0
        for rl in self.row_limits:
            rl.inequalities(kin, ws.G[row:row + rl.n_rows], ws.h[row:row + rl.n_rows])
            row += rl.n_rows
        return ws.problem


__all__ = ["FusedDiffIKController"]
