"""Assemble the differential-IK QP from tasks and limits.

The QP, over the joint velocity command ``v`` (rad/s) held for one period ``dt``::

    min_v  1/2 v^T H v + c^T v   s.t.  lb <= v <= ub,  G v <= h

``H`` and ``c`` are the sums of the tasks' pieces (:class:`controllers.tasks.Task`), ``lb``/``ub``
the intersection of the joint limits' bounds (:class:`controllers.limits.BoundLimit`) and
``G``/``h`` the stacked inequality rows (:class:`controllers.limits.RowLimit`); crossed bounds
are merged when they are rounding and reported otherwise. The problem is solved by
:mod:`controllers.solvers` (:func:`solve_ik` does both).
"""

from __future__ import annotations

import operator
from collections.abc import Sequence

import numpy as np
import qpsolvers

from controllers.errors import QPInfeasibleError
from controllers.kinematics import Kinematics
from controllers.limits import BoundLimit, RowLimit
from controllers.solvers import solve_problem
from controllers.tasks import Task


class QPWorkspace:
    """Preallocated QP arrays and the :class:`qpsolvers.Problem` that points at them.

    Parameters
    ----------
    n : int
        Number of decision variables (joints).
    n_rows : int
        Number of inequality rows ``G v <= h`` (0 for bounds only).

    Attributes
    ----------
    H : numpy.ndarray, shape (n, n)
    H_diagonal : numpy.ndarray, shape (n,)
        Writable view of the diagonal of ``H``.
    c : numpy.ndarray, shape (n,)
    bounds : numpy.ndarray, shape (2 n,)
        ``[ub; lb]`` (rad/s); ``ub`` and ``lb`` are views of its halves.
    G : numpy.ndarray, shape (n_rows, n), or None
    h : numpy.ndarray, shape (n_rows,), or None
    problem : qpsolvers.Problem
        The problem made of these arrays (no copies).
    """

    def __init__(self, n: int, n_rows: int = 0) -> None:
        self.n, self.n_rows = n, n_rows
        self.H = np.zeros((n, n))
        # Writable view of H's diagonal, for terms that are multiples of the identity.
        self.H_diagonal = self.H.reshape(-1)[:: n + 1]
        self.c = np.zeros(n)
        # ub and lb are the halves of one buffer so that both can be computed by one operation.
        self.bounds = np.concatenate([np.full(n, np.inf), np.full(n, -np.inf)])
        self.ub = self.bounds[:n]
        self.lb = self.bounds[n:]
        self.G = np.zeros((n_rows, n)) if n_rows else None
        self.h = np.zeros(n_rows) if n_rows else None
        self.problem = qpsolvers.Problem(self.H, self.c, self.G, self.h, lb=self.lb, ub=self.ub)


def _infeasible_message(bad: np.ndarray, q: np.ndarray,
                        dq_prev: np.ndarray, dt: float, limits: Sequence[BoundLimit],
                        joint_names: Sequence[str] | None) -> str:
    parts = []
    for j in np.flatnonzero(bad):
        name = joint_names[j] if joint_names is not None else f"joint {j + 1}"
        detail = []
        for limit in limits:
            lo, hi = np.full(q.size, -np.inf), np.full(q.size, np.inf)
            limit.bounds(q, dq_prev, dt, lo, hi)
            detail.append(f"{limit.name} [{lo[j]:.6g}, {hi[j]:.6g}]")
        parts.append(f"{name} at q={q[j]:.6g} rad, previous command {dq_prev[j]:.6g} rad/s: "
                     + ", ".join(detail) + " rad/s")
    return ("joint velocity bounds have an empty intersection for "
            + "; ".join(parts) + " (the joint cannot stay within its position limit under its "
            "acceleration limit; was the state reset after a jump?)")


# Bounds that cross by less than this (rad/s) are rounding, not infeasibility: a joint riding its
# braking curve has lower bound == upper bound in exact arithmetic.
BOUND_ROUNDING = 1e-9


def resolve_empty_bounds(ws: QPWorkspace, q: np.ndarray, dq_prev: np.ndarray, dt: float,
                          limits: Sequence[BoundLimit], joint_names: Sequence[str] | None) -> None:
    """Handle crossed bounds ``ws.lb > ws.ub`` (rad/s) after the limits were intersected.

    Crossings within :data:`BOUND_ROUNDING` (relative) are merged to their midpoint in place;
    larger ones raise QPInfeasibleError naming the joints and each limit's interval.
    """
    gap = ws.lb - ws.ub
    bad = gap > BOUND_ROUNDING * np.maximum(1.0, np.abs(ws.lb))
    if bad.any():
        raise QPInfeasibleError(_infeasible_message(bad, q, dq_prev, dt, limits,
                                                    joint_names))
    crossed = gap > 0
    mid = 0.5 * (ws.lb[crossed] + ws.ub[crossed])
    ws.lb[crossed] = mid
    ws.ub[crossed] = mid


def build_qp(kin: Kinematics, tasks: Sequence[Task], limits: Sequence[BoundLimit],
             dq_prev: np.ndarray, dt: float, row_limits: Sequence[RowLimit] = (),
             workspace: QPWorkspace | None = None,
             joint_names: Sequence[str] | None = None) -> qpsolvers.Problem:
    """Assemble the QP at one state.

    Parameters
    ----------
    kin : Kinematics
        TCP pose and Jacobian at the measured configuration ``kin.q`` (rad).
    tasks : sequence of Task
        Objective terms.
    limits : sequence of BoundLimit
        Box-bound limits, intersected.
    dq_prev : numpy.ndarray, shape (n,)
        Previous velocity command (rad/s).
    dt : float
        Control period (s).
    row_limits : sequence of RowLimit
        Inequality-row limits; their total ``n_rows`` must match the workspace.
    workspace : QPWorkspace, optional
        Buffers to reuse; a new one is made if omitted.
    joint_names : sequence of str, optional
        Names used in error messages.

    Returns
    -------
    qpsolvers.Problem
        The problem, backed by the workspace's arrays.

    Raises
    ------
    QPInfeasibleError
        If the box bounds of some joint have an empty intersection (the message names it);
        bounds crossing by less than :data:`BOUND_ROUNDING` (relative) are merged instead.
    """
    n = kin.q.size
    n_rows = sum(r.n_rows for r in row_limits) if row_limits else 0
    if workspace is None:
        workspace = QPWorkspace(n, n_rows)
    elif workspace.n != n or workspace.n_rows != n_rows:
        raise ValueError(f"workspace is for {workspace.n} variables and {workspace.n_rows} rows,"
                         f" the problem has {n} and {n_rows}")
    ws = workspace
    ws.H.fill(0.0)
    ws.c.fill(0.0)
    for task in tasks:
        task.contribute(kin, ws.H, ws.c)
    ws.lb.fill(-np.inf)
    ws.ub.fill(np.inf)
    for limit in limits:
        limit.bounds(kin.q, dq_prev, dt, ws.lb, ws.ub)
    if any(map(operator.gt, ws.lb.tolist(), ws.ub.tolist())):
        resolve_empty_bounds(ws, kin.q, dq_prev, dt, limits, joint_names)
    row = 0
    for rl in row_limits:
        rl.inequalities(kin, ws.G[row:row + rl.n_rows], ws.h[row:row + rl.n_rows])
        row += rl.n_rows
    return ws.problem


def solve_ik(kin: Kinematics, tasks: Sequence[Task], limits: Sequence[BoundLimit],
             dq_prev: np.ndarray, dt: float, solver: str = "daqp",
             initvals: np.ndarray | None = None, tolerance: float = 1e-9,
             row_limits: Sequence[RowLimit] = (), workspace: QPWorkspace | None = None,
             joint_names: Sequence[str] | None = None) -> np.ndarray:
    """Assemble and solve one differential-IK QP (:func:`build_qp` then :func:`solve_problem`).

    Returns
    -------
    numpy.ndarray, shape (n,)
        Joint velocity command (rad/s) for the next period.
    """
    problem = build_qp(kin, tasks, limits, dq_prev, dt, row_limits=row_limits,
                       workspace=workspace, joint_names=joint_names)
    return solve_problem(problem, solver, initvals=initvals, tolerance=tolerance)
