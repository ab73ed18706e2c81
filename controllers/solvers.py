"""The QP solvers behind the differential IK: options, dispatch and the unconstrained shortcut.

Each supported solver (DAQP, OSQP, ProxQP, through qpsolvers) gets explicit tolerances because
the defaults (notably OSQP's 1e-3) are far too loose for a 1 kHz velocity command.
:func:`solve_problem` solves a problem assembled by :func:`controllers.qp.build_qp`;
:func:`unconstrained_solution` returns the optimum without a solver when no constraint is active.
"""

from __future__ import annotations

import contextlib
import math
import operator
import os
import sys
import warnings
from collections.abc import Iterator

import numpy as np
import qpsolvers
import scipy.linalg.lapack
import scipy.sparse

from controllers.errors import QPError, QPInfeasibleError, UnknownSolverError

SUPPORTED_SOLVERS = ("daqp", "osqp", "proxqp")

# Per-solver functions of qpsolvers (name -> solve_problem-like function), as used by
# qpsolvers.solve_problem itself.
_SOLVE_FUNCTION = qpsolvers.solvers.solve_function
_SOLVE_DAQP = _SOLVE_FUNCTION.get("daqp")
_dposv = scipy.linalg.lapack.dposv
_le = operator.le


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

