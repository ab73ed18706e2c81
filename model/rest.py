"""Plans that start and end at rest: ProMP weights constrained to zero velocity and acceleration
at the ends of the motion (docs/design.md, "Plans at rest").

A ProMP fitted by least squares to demonstrations that rest at both ends does not rest itself:
the basis rounds off the transition from standing still to moving, and its mean leaves with
0.02-0.06 m/s on the paper's tasks. The rows of H are the basis derivatives at phase 0 and/or 1
(velocity, and acceleration with ``order=2``) for every DoF, so H omega = 0 is rest there.
Derivatives with respect to the phase vanish exactly when those with respect to time do, so H
does not depend on the duration.

The constraint is built into the fit rather than imposed afterwards: every demonstration's
weights are the least-squares fit within the null space of H (the demonstrations do rest, so the
constraint agrees with the data), and the covariance jitter is added within that null space too.
Then every mean, covariance and regression on [w; s] is supported on it, and every sample of
every mode satisfies H omega = 0 up to rounding. (Conditioning the fitted Gaussian on
H omega = 0 instead moved E[omega | w, s] of a demonstration 13 cm away from it: the demos'
fitted weights break the constraint slightly, and the small residual variance of H omega given
[w; s] amplified the correction.)
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from .basis import RBFBasis
from .errors import InvalidInputError

__all__ = ["REST_MODES", "demos_at_rest", "rest_ends", "rest_matrix", "rest_null_space"]

#: Values of the ``rest`` setting of :class:`~model.promp.ProMP` and
#: :class:`~model.writhe_promp.WritheProMP`.
REST_MODES = ("auto", "both", "start", "end", "none")

# A demo rests at an end when, over this fraction of its duration, it stays within _REST_TOL of
# its extent of the end point; an end of the set rests when _QUORUM of its demos do.
_REST_WINDOW = 0.05
_REST_TOL = 0.01
_QUORUM = 0.8


def demos_at_rest(times: list[np.ndarray], positions: list[np.ndarray]) -> tuple[bool, bool]:
    """Whether the demonstrations start and end at rest.

    An end of one demonstration is at rest when its points over the first (last) 5 % of its
    duration stay within 1 % of its extent (bounding-box diagonal) of its first (last) point:
    0.5 mm of sensor noise on a 30 cm motion passes, a motion leaving at 0.1 m/s does not (it
    covers centimetres in that time). An end of the set is at rest when 80 % of the
    demonstrations are.

    Parameters
    ----------
    times : list of ndarray, each (n_i,)
        Sample times (s), from 0.
    positions : list of ndarray, each (n_i, d)
        Positions (m).

    Returns
    -------
    start, end : bool
    """
    votes = np.zeros((len(positions), 2), dtype=bool)
    for k, (t, y) in enumerate(zip(times, positions, strict=True)):
        extent = float(np.linalg.norm(np.ptp(y, axis=0)))
        if extent == 0:
            votes[k] = True
            continue
        win = _REST_WINDOW * t[-1]
        head, tail = y[t <= win], y[t >= t[-1] - win]
        votes[k, 0] = np.max(np.linalg.norm(head - y[0], axis=1)) <= _REST_TOL * extent
        votes[k, 1] = np.max(np.linalg.norm(tail - y[-1], axis=1)) <= _REST_TOL * extent
    start, end = votes.mean(axis=0) >= _QUORUM
    return bool(start), bool(end)


def rest_ends(rest: str, times: list[np.ndarray], positions: list[np.ndarray]) -> tuple[str, ...]:
    """The ends (``"start"``, ``"end"``) a ``rest`` setting conditions on (:data:`REST_MODES`).

    ``"auto"``: the ends at which the demonstrations rest (:func:`demos_at_rest`).
    """
    if rest not in REST_MODES:
        raise InvalidInputError(f"rest must be one of {REST_MODES}, got {rest!r}")
    if rest == "auto":
        start, end = demos_at_rest(times, positions)
        return tuple(e for e, at_rest in (("start", start), ("end", end)) if at_rest)
    return {"both": ("start", "end"), "start": ("start",), "end": ("end",), "none": ()}[rest]


def _rows(basis: RBFBasis, ends: tuple[str, ...], order: int) -> np.ndarray:
    """Phase derivatives (orders 1..order) of the basis at the ends: (order * n_ends, n_basis)."""
    if isinstance(order, bool) or order not in (1, 2):
        raise InvalidInputError(f"rest_order must be 1 (velocity) or 2 (and acceleration), "
                                f"got {order!r}")
    z = np.array([{"start": 0.0, "end": 1.0}[e] for e in ends])
    if z.size == 0:
        return np.zeros((0, basis.n_basis))
    return np.concatenate(basis(z)[1 : order + 1])


def rest_matrix(basis: RBFBasis, n_dofs: int, ends: tuple[str, ...], order: int) -> np.ndarray:
    """H: the rows of the basis derivatives (orders 1..``order``) at the given ends.

    Parameters
    ----------
    basis : RBFBasis
    n_dofs : int
    ends : tuple of str
        Subset of ``("start", "end")``.
    order : int
        1: zero velocity; 2: zero velocity and acceleration.

    Returns
    -------
    ndarray, shape (len(ends) * order * n_dofs, n_dofs * n_basis)
        ``H @ omega`` stacks the phase derivatives of the trajectory at those ends (weights
        stacked per DoF, ``omega[d * n_basis + b]``).
    """
    return np.kron(np.eye(n_dofs), _rows(basis, ends, order))


def rest_null_space(basis: RBFBasis, ends: tuple[str, ...], order: int) -> np.ndarray:
    """Orthonormal basis N of the weights of one DoF that rest at the given ends.

    Returns
    -------
    ndarray, shape (n_basis, n_basis - order * len(ends))
        Columns spanning {omega_d : H_d omega_d = 0}; the identity when no end rests.
    """
    rows = _rows(basis, ends, order)
    if len(rows) == 0:
        return np.eye(basis.n_basis)
    return linalg.null_space(rows)
