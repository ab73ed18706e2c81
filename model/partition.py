"""Choosing the cuts among the candidates (Eqs. (19)-(20)) and how many to make.

The paper enumerates the power set of the M candidates and writes Eq. (19) as an argmax; it must
be an argmin: D is a residual and the factor ``1 + #p/M`` penalizes cuts. Because the parts are
contiguous and D is a sum over parts, the smallest D with exactly k cuts, D_k, and the cuts that
reach it follow from dynamic programming over (last cut, k). Both solvers read the same table of
part costs, so they are compared on the search alone; the exhaustive one is kept as the
reference.

How many cuts: the paper's penalty at most doubles D, so with M candidates a cut only has to
lower D by about 1/M to pay, and it accepts nearly every candidate (docs/design.md, "Segment
discovery"). :func:`partition_fewest` takes the fewest cuts whose D_k is within a residual
budget instead; :func:`partition_dp` and :func:`partition_exhaustive` keep the paper's rule.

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

from ._validation import as_finite_array, as_nonnegative_float, as_positive_int
from .errors import InvalidInputError

__all__ = [
    "Partition",
    "part_cost_table",
    "partition_dp",
    "partition_exhaustive",
    "partition_fewest",
]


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
        Tie band used: values within ``tol`` of the minimum counted as equal.
    cuts_per_k : tuple of tuple of int
        ``cuts_per_k[k]``: the cuts reaching D_k.
    rule : str
        ``"paper"`` (argmin of h, Eq. (19)) or ``"fewest"`` (:func:`partition_fewest`).
    """

    cuts: tuple[int, ...]
    cost: float
    residual: float
    best_residual_per_k: np.ndarray
    tol: float
    cuts_per_k: tuple[tuple[int, ...], ...] = ()
    rule: str = "paper"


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


def _dp_all_k(c: np.ndarray) -> tuple[np.ndarray, tuple[tuple[int, ...], ...]]:
    """D_k and the cuts reaching it for every k = 0..M, by dynamic programming."""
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
    per_k = []
    for k_best in range(m + 1):
        cuts, j = [], m + 1
        for k in range(k_best, 0, -1):
            j = int(arg[k, j])
            cuts.append(j)
        per_k.append(tuple(reversed(cuts)))
    return f[:, m + 1], tuple(per_k)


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
    best, per_k = _dp_all_k(c)
    k_best = _select(best, m, tol)
    d = float(best[k_best])
    return Partition(per_k[k_best], float(d * _penalty(k_best, m)), d, best, tol, per_k)


def partition_fewest(part_costs: ArrayLike, max_residual: float, band: float = 0.5) -> Partition:
    """The fewest cuts whose residual D_k is within a budget: the stopping rule of Sect. 3.2.

    k* = min { k : D_k <= max(max_residual, (1 + band)^2 min_k D_k) }, and the cuts are the
    dynamic programme's for k* (the exact argmin of D with k* cuts, Eq. (19)). A cut is made
    only while the parts are not yet flat to within the budget; when no number of cuts gets
    there, only cuts that bring the RMS residual within ``band`` of the best reachable one.

    Parameters
    ----------
    part_costs : array_like, shape (M + 2, M + 2)
        Part residuals, see :func:`part_cost_table`.
    max_residual : float
        Residual budget (units of D, m^2).
    band : float, default 0.5
        Relative band on the RMS residual sqrt(D) used when the budget cannot be met.

    Returns
    -------
    Partition
        With ``rule="fewest"``; ``cost`` is h of Eq. (20) of the chosen cuts, for reference.
    """
    c = _check_table(part_costs)
    max_residual = as_nonnegative_float(max_residual, "max_residual")
    band = as_nonnegative_float(band, "band")
    m = len(c) - 2
    best, per_k = _dp_all_k(c)
    bound = max(max_residual, (1.0 + band) ** 2 * float(best.min()))
    k = int(np.flatnonzero(best <= bound)[0])
    d = float(best[k])
    return Partition(per_k[k], float(d * _penalty(k, m)), d, best, 0.0, per_k, "fewest")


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
    per_k = tuple(subsets[int(np.flatnonzero(n_cuts == k)[np.argmin(d_all[n_cuts == k])])]
                  for k in range(m + 1))
    return Partition(subsets[pick], float(h[pick]), float(d_all[pick]), best, tol, per_k)
