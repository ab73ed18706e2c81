"""Choosing the cuts: argmin of h(p) = D(p)(1 + #p/M) over subsets of candidates (Eqs. (19)-(20)).

The paper enumerates the power set of the M candidates and writes Eq. (19) as an argmax; it must
be an argmin (docs/design.md): D is a residual, ``1 + #p/M`` penalizes cuts. Because the
parts are contiguous and D is a sum over parts, the smallest D with exactly k cuts, D_k, follows
from dynamic programming over (last cut, k), and the optimum is the best k of D_k(1 + k/M). Both
solvers read the same table of part costs, so they are compared on the search alone; the
exhaustive one is kept as the reference.

Boundaries are numbered 0 (trajectory start), 1..M (candidates, in order of time), M + 1 (end);
``part_costs[i, j]`` is the residual of the part from boundary i to boundary j (i < j).

Ties: h values within ``tol`` of the minimum count as equal and the fewest cuts win (a planar
curve has D = 0 up to rounding for every subset; without this rounding would pick the cuts).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike

from model.errors import InvalidInputError

from ._validation import as_finite_array, as_nonnegative_float, as_positive_int

__all__ = ["Partition", "part_cost_table", "partition_dp", "partition_exhaustive"]


@dataclass(frozen=True)
class Partition:
    """An optimal choice of cuts.

    Attributes
    ----------
    cuts : tuple of int
        Chosen candidates as boundary numbers in 1..M, increasing (empty: no cut).
    cost : float
        h(p) = D(p)(1 + #p/M) of the chosen cuts (Eq. (20)); D(p) when M = 0.
    residual : float
        D(p) of the chosen cuts.
    best_residual_per_k : ndarray, shape (M + 1,)
        D_k, the smallest residual with exactly k cuts.
    tol : float
        Tie band used: h values within ``tol`` of the minimum counted as equal.
    """

    cuts: tuple[int, ...]
    cost: float
    residual: float
    best_residual_per_k: np.ndarray
    tol: float


def part_cost_table(n_candidates: int, part_cost: Callable[[int, int], float]) -> np.ndarray:
    """Evaluate ``part_cost(i, j)`` once for every part 0 <= i < j <= M + 1.

    Parameters
    ----------
    n_candidates : int
        M, the number of candidates.
    part_cost : callable
        ``part_cost(i, j) -> float``, residual (>= 0) of the part between boundaries i and j.

    Returns
    -------
    ndarray, shape (M + 2, M + 2)
        Part costs above the diagonal, ``inf`` elsewhere.
    """
    b = as_positive_int(n_candidates, "n_candidates", minimum=0) + 2
    table = np.full((b, b), np.inf)
    for i in range(b - 1):
        for j in range(i + 1, b):
            table[i, j] = part_cost(i, j)
    return _check_table(table)


def _check_table(part_costs) -> np.ndarray:
    table = np.asarray(part_costs, dtype=float)
    if table.ndim != 2 or table.shape[0] != table.shape[1] or table.shape[0] < 2:
        raise InvalidInputError(f"part_costs must be square (M + 2, M + 2), got {table.shape}")
    upper = table[np.triu_indices(len(table), k=1)]
    as_finite_array(upper, "part_costs (above the diagonal)")
    if np.any(upper < 0):
        raise InvalidInputError("part costs are residuals and must be >= 0")
    # Entries on or below the diagonal are not parts.
    return np.where(np.triu(np.ones(table.shape, dtype=bool), k=1), table, np.inf)


def _penalty(k, m: int):
    return 1.0 + np.asarray(k) / m if m > 0 else np.ones_like(np.asarray(k, dtype=float))


def _select(best_per_k: np.ndarray, m: int, tol: float) -> int:
    """Fewest cuts whose h is within ``tol`` of the smallest h."""
    h = best_per_k * _penalty(np.arange(m + 1), m)
    return int(np.flatnonzero(h <= h.min() + tol)[0])


def partition_dp(part_costs: ArrayLike, tol: float = 0.0) -> Partition:
    """Exact argmin of h(p) (Eqs. (19)-(20)) by dynamic programming over (last cut, k).

    ``f[k, j]`` is the smallest residual covering boundaries 0..j with k cuts, the last one
    strictly before j: ``f[0, j] = c[0, j]`` and ``f[k, j] = min_{k <= i < j} f[k-1, i] + c[i, j]``,
    so D_k = f[k, M + 1] takes O(M^2) operations per k, O(M^3) in all, instead of 2^M subsets.

    Parameters
    ----------
    part_costs : array_like, shape (M + 2, M + 2)
        Part residuals, see :func:`part_cost_table`.
    tol : float, default 0
        h values within ``tol`` of the minimum tie; the fewest cuts win.

    Returns
    -------
    Partition
    """
    c = _check_table(part_costs)
    tol = as_nonnegative_float(tol, "tol")
    m = len(c) - 2
    f = np.full((m + 1, m + 2), np.inf)
    arg = np.zeros((m + 1, m + 2), dtype=int)
    f[0] = c[0]
    cut_rows = np.arange(m + 2)
    for k in range(1, m + 1):
        # Only boundaries 1..M may be the last cut; boundary 0 is the start.
        prev = np.where((cut_rows >= 1) & (cut_rows <= m), f[k - 1], np.inf)
        total = prev[:, None] + c
        arg[k] = np.argmin(total, axis=0)
        f[k] = total[arg[k], cut_rows]
    best = f[:, m + 1]
    k_best = _select(best, m, tol)
    cuts, j = [], m + 1
    for k in range(k_best, 0, -1):
        j = int(arg[k, j])
        cuts.append(j)
    cuts.reverse()
    d = float(best[k_best])
    return Partition(tuple(cuts), float(d * _penalty(k_best, m)), d, best, tol)


def partition_exhaustive(part_costs: ArrayLike, tol: float = 0.0) -> Partition:
    """Argmin of h(p) over the whole power set of candidates (Eq. (19), the paper's search).

    The reference for :func:`partition_dp`: 2^M subsets, each summed part by part.

    Parameters
    ----------
    part_costs : array_like, shape (M + 2, M + 2)
        Part residuals, see :func:`part_cost_table`.
    tol : float, default 0
        h values within ``tol`` of the minimum tie; the fewest cuts win.

    Returns
    -------
    Partition
    """
    c = _check_table(part_costs)
    tol = as_nonnegative_float(tol, "tol")
    m = len(c) - 2
    subsets, residuals = [], []
    for k in range(m + 1):
        for cuts in combinations(range(1, m + 1), k):
            bounds = (0, *cuts, m + 1)
            subsets.append(cuts)
            residuals.append(sum(c[a, b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)))
    d_all = np.array(residuals)
    n_cuts = np.array([len(p) for p in subsets])
    h = d_all * _penalty(n_cuts, m)
    # Within the tie band: fewest cuts first, then the smallest h.
    band = np.flatnonzero(h <= h.min() + tol)
    pick = band[np.lexsort((h[band], n_cuts[band]))[0]]
    best = np.array([d_all[n_cuts == k].min() for k in range(m + 1)])
    return Partition(subsets[pick], float(h[pick]), float(d_all[pick]), best, tol)
