"""Assemble the differential-IK QP from tasks and limits and solve it through qpsolvers.

The QP, over the joint velocity command ``v`` (rad/s) held for one period ``dt``::

    min_v  1/2 v^T H v + c^T v   s.t.  lb <= v <= ub,  G v <= h

``H`` and ``c`` are the sums of the tasks' pieces (:mod:`controllers.tasks`), ``lb``/``ub`` the
intersection of the joint limits' bounds and ``G``/``h`` the stacked inequality rows
(:mod:`controllers.limits`). The solver is a setting; each gets explicit tolerances because the
defaults (notably OSQP's 1e-3) are far too loose for a 1 kHz velocity command.
"""

from __future__ import annotations

import contextlib
import math
import operator
import os
import sys
import warnings
from collections.abc import Iterator, Sequence
from typing import Protocol

import numpy as np
import qpsolvers
import scipy.linalg.lapack
import scipy.sparse

from controllers.errors import QPError, QPInfeasibleError, UnknownSolverError
from controllers.panda import Kinematics

SUPPORTED_SOLVERS = ("daqp", "osqp", "proxqp")

# Per-solver functions of qpsolvers (name -> solve_problem-like function), as used by
# qpsolvers.solve_problem itself.
_SOLVE_FUNCTION = qpsolvers.solvers.solve_function
_SOLVE_DAQP = _SOLVE_FUNCTION.get("daqp")
_dposv = scipy.linalg.lapack.dposv
_le = operator.le


class Task(Protocol):
    def contribute(self, kin: Kinematics, H: np.ndarray, c: np.ndarray) -> None: ...


class BoundLimit(Protocol):
    name: str

    def bounds(self, q: np.ndarray, dq_prev: np.ndarray, dt: float, lb: np.ndarray,
               ub: np.ndarray) -> None: ...


class RowLimit(Protocol):
    name: str
    n_rows: int

    def inequalities(self, kin: Kinematics, G: np.ndarray, h: np.ndarray) -> None: ...


def check_solver(solver: str) -> str:
    """Return ``solver`` if it is supported and installed, else raise UnknownSolverError."""
    if solver not in SUPPORTED_SOLVERS:
        raise UnknownSolverError(f"QP solver {solver!r} is not supported; choose one of "
                                 f"{SUPPORTED_SOLVERS}")
    if solver not in qpsolvers.available_solvers:
        raise UnknownSolverError(f"QP solver {solver!r} is not installed (qpsolvers has "
                                 f"{qpsolvers.available_solvers}); pip install {solver}")
    return solver


def solver_options(solver: str, tolerance: float = 1e-9) -> dict:
    """Solver keyword arguments for a target accuracy ``tolerance`` on ``v`` (rad/s).

    DAQP is an active-set method and solves to machine precision; its primal tolerance is set
    directly. ProxQP gets ``eps_abs = tolerance`` and the same bound on its duality gap, on its
    dense backend. OSQP (ADMM) cannot reach 1e-9 in reasonable time, so it stops at
    ``10 tolerance`` (within [1e-10, 1e-7]) and polishes: polishing solves the KKT system of the
    detected active set, which recovers a high-accuracy solution when the active set is right
    (see :func:`solve_problem`).
    """
    check_solver(solver)
    if solver == "daqp":
        return {"primal_tol": tolerance, "dual_tol": min(tolerance, 1e-12)}
    if solver == "proxqp":
        # Primal/dual residuals alone leave errors of ~1e-6 rad/s on this ill-conditioned
        # Hessian (smallest eigenvalue ~ the posture weight); the duality-gap test removes them
        # for one or two more iterations.
        return {"eps_abs": tolerance, "eps_rel": 0.0, "check_duality_gap": True,
                "eps_duality_gap_abs": tolerance, "eps_duality_gap_rel": 0.0,
                "backend": "dense"}
    eps = min(max(10.0 * tolerance, 1e-10), 1e-7)
    # OSQP 1.x names the option "polishing" ("polish" is deprecated) and wants raise_error
    # explicit; failures are turned into QPError here anyway.
    return {"eps_abs": eps, "eps_rel": eps, "polishing": True, "max_iter": 20000,
            "raise_error": False}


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


@contextlib.contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    """Send file descriptor 1 to /dev/null for the duration (C-level prints included).

    OSQP 1.x prints "Polishing not needed" on every solve without active constraints whatever
    its ``verbose`` setting (osqp/osqp issue #785); at 1 kHz that floods the log.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _solve_osqp(problem: qpsolvers.Problem, initvals: np.ndarray | None,
                options: dict) -> qpsolvers.Solution:
    # ADMM stops at eps-level residuals; with the ill-conditioned IK Hessian (posture and
    # damping weights of 1e-3 and below) that can mean 1e-5 rad/s of error in v. Polishing
    # removes it, but fails when the detected active set is wrong (seen after warm starts when
    # a bound becomes active): then retry cold with a 100x tighter tolerance.
    with _c_stdout_silenced(), warnings.catch_warnings():
        # qpsolvers warns on a non-solved status; it becomes a QP*Error in solve_problem.
        warnings.filterwarnings("ignore", message="OSQP exited with status")
        solution = qpsolvers.solve_problem(problem, "osqp", initvals=initvals, **options)
        if solution.found and solution.extras["info"].status_polish < 0:
            tighter = dict(options, eps_abs=options["eps_abs"] / 100,
                           eps_rel=options["eps_rel"] / 100)
            solution = qpsolvers.solve_problem(problem, "osqp", **tighter)
    return solution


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


def solve_problem(problem: qpsolvers.Problem, solver: str = "daqp",
                  initvals: np.ndarray | None = None, tolerance: float = 1e-9,
                  options: dict | None = None) -> np.ndarray:
    """Solve an assembled QP with the named solver.

    Parameters
    ----------
    problem : qpsolvers.Problem
        From :func:`build_qp` (dense arrays).
    solver : str
        One of :data:`SUPPORTED_SOLVERS`.
    initvals : numpy.ndarray, shape (n,), optional
        Warm start (the previous solution); DAQP uses it to guess the active set, OSQP and
        ProxQP as their initial primal iterate.
    tolerance : float
        Target accuracy on the solution (rad/s), see :func:`solver_options`.
    options : dict, optional
        Precomputed ``solver_options(solver, tolerance)`` (saves its cost at 1 kHz).

    Returns
    -------
    numpy.ndarray, shape (n,)
        The optimal command (rad/s).

    Raises
    ------
    QPInfeasibleError
        If the solver finds no solution although inequality rows are present (they are
        inconsistent with the bounds).
    QPError
        On any other solver failure, or a solution violating the bounds beyond tolerance.
    """
    if options is None:
        options = solver_options(solver, tolerance)
    if solver == "daqp" and _SOLVE_DAQP is not None:
        # The 1 kHz path: qpsolvers' DAQP entry point (what qpsolvers.solve_problem dispatches
        # to after check_constraints) and a solution that needs no clipping (active set).
        problem.check_constraints()
        try:
            solution = _SOLVE_DAQP(problem, initvals, **options)
        except (ValueError, ArithmeticError) as exc:
            raise QPError(f"daqp failed on the IK QP: {exc}") from exc
        x = solution.x
        # A NaN anywhere makes the sum NaN (a Python sum is cheapest on a few elements).
        if solution.found and x is not None and math.isfinite(sum(x.tolist())):
            return x
        _raise_not_solved(problem, solver)
    if solver == "osqp":
        # OSQP is sparse; converting here spares qpsolvers a conversion warning.
        problem = qpsolvers.Problem(scipy.sparse.csc_matrix(problem.P), problem.q,
                                    None if problem.G is None else
                                    scipy.sparse.csc_matrix(problem.G),
                                    problem.h, lb=problem.lb, ub=problem.ub)
    solve = _SOLVE_FUNCTION.get(solver)
    if solve is None or solver not in SUPPORTED_SOLVERS:
        check_solver(solver)  # raises UnknownSolverError
    try:
        if solver == "osqp":
            solution = _solve_osqp(problem, initvals, options)
        else:
            problem.check_constraints()
            solution = solve(problem, initvals=initvals, **options)
    except (ValueError, ArithmeticError) as exc:
        raise QPError(f"{solver} failed on the IK QP: {exc}") from exc
    x = solution.x
    if not solution.found or x is None or not math.isfinite(sum(x.tolist())):
        _raise_not_solved(problem, solver)
    # First-order solvers stop within tolerance of the box: clip so bounds hold exactly, and
    # reject a solution that was not within tolerance in the first place.
    clipped = np.clip(x, problem.lb, problem.ub)
    violation = float(np.max(np.abs(clipped - x)))
    if violation > 1e3 * max(tolerance, 1e-9):
        raise QPError(f"{solver} returned a command outside the joint bounds by "
                      f"{violation:.3g} rad/s")
    return clipped


def unconstrained_solution(problem: qpsolvers.Problem) -> np.ndarray | None:
    """The QP's optimum if no constraint is active at it, else None (then call a solver).

    For a strictly convex QP (``P`` positive definite) the unconstrained minimizer
    ``x* = -P^-1 q`` is unique. If it satisfies every bound ``lb <= x* <= ub`` and row
    ``G x* <= h``, it is feasible and, with all multipliers zero, satisfies the KKT
    conditions, so it IS the optimum: a solver would return the same point (an active-set
    solver such as DAQP does exactly this solve, from an empty working set). The test has no
    slack: a minimizer outside any bound by any amount, however small, is left to the
    solver. ``x*`` comes from one LAPACK Cholesky solve (``dposv``) of the ``(n, n)``
    system.

    Parameters
    ----------
    problem : qpsolvers.Problem
        Dense ``P`` (n, n), which the caller knows to be positive definite (e.g. it contains
        ``mu I`` with ``mu > 0``: the controller's posture and damping terms), and ``q`` (n,);
        ``lb``/``ub`` (n,) and ``G`` (m, n)/``h`` (m,) optional; no equality rows.

    Returns
    -------
    numpy.ndarray, shape (n,), or None
        ``x*`` (a new array), or None if it violates a bound or row, or if the Cholesky
        factorization fails (``P`` not numerically positive definite) or gives non-finite
        values.
    """
    if problem.A is not None:
        return None
    # P is symmetric: its transpose is a Fortran-ordered view of the same matrix, which
    # spares f2py a reordering copy (it still copies, since P must survive for the solver).
    _, x, info = _dposv(problem.P.T, problem.q)
    if info != 0:
        return None
    np.negative(x, out=x)
    xs = x.tolist()
    if not math.isfinite(sum(xs)):
        return None
    # On 7 elements, Python comparisons over lists are cheaper than numpy reductions.
    ub, lb = problem.ub, problem.lb
    if ub is not None and not all(map(_le, xs, ub.tolist())):
        return None
    if lb is not None and not all(map(_le, lb.tolist(), xs)):
        return None
    G = problem.G
    if G is not None and not all(map(_le, G.dot(x).tolist(), problem.h.tolist())):
        return None
    return x


def _raise_not_solved(problem: qpsolvers.Problem, solver: str) -> None:
    if problem.G is not None:
        raise QPInfeasibleError(f"{solver} found no solution: the {problem.G.shape[0]} "
                                "inequality rows are inconsistent with the joint bounds")
    raise QPError(f"{solver} did not solve the IK QP (bounds only, so not infeasible)")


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
