"""Curvature, radius and centres of curvature of a trajectory (Eqs. (4)-(7)).

kappa = |y' x y''| / |y'|^3 (Eq. (4)), R = 1 / kappa, C = y + R n (Eq. (5)) with n the unit
principal normal: the component of y'' orthogonal to y', normalized (docs/design.md; equal to the
direction of Eq. (6) for a smooth curve).

Two places have no finite radius: straight parts (y' x y'' = 0, R -> inf) and points at rest
(y' = 0, kappa undefined). Both get kappa = 0, R = radius_max and n = 0, so C = y there, and R is
clipped at ``radius_max`` everywhere, so nothing is ever NaN or inf.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from model.errors import InvalidInputError

from ._validation import as_finite_array, as_increasing_times, as_nonnegative_float

__all__ = ["Curvature", "curvature_from_derivatives", "curvature_from_samples"]

# A speed below this fraction of the largest speed counts as rest (kappa undefined there).
_REST_FRACTION = 1e-9


@dataclass(frozen=True)
class Curvature:
    """Curvature quantities along a trajectory of n points.

    Attributes
    ----------
    kappa : numpy.ndarray, shape (n,)
        Curvature (1/m); 0 where undefined (at rest) or straight.
    radius : numpy.ndarray, shape (n,)
        Radius of curvature 1 / kappa (m), clipped at ``radius_max``.
    centers : numpy.ndarray, shape (n, 3)
        Centres of curvature y + R n (m); equal to y where n is undefined.
    normals : numpy.ndarray, shape (n, 3)
        Unit principal normals; 0 where undefined.
    binormals : numpy.ndarray, shape (n, 3)
        y' x y'' (m^2/s^3), not normalized; orients the segment normals.
    radius_max : float
        The clip level used for ``radius`` (m).
    """

    kappa: np.ndarray
    radius: np.ndarray
    centers: np.ndarray
    normals: np.ndarray
    binormals: np.ndarray
    radius_max: float


def _as_trajectory(x, name: str, n: int | None = None) -> np.ndarray:
    arr = as_finite_array(x, name, ndim=2, last=(2, 3))
    if n is not None and len(arr) != n:
        raise InvalidInputError(f"{name} has {len(arr)} points but positions has {n}")
    if arr.shape[1] == 2:
        arr = np.column_stack([arr, np.zeros(len(arr))])
    return arr


def curvature_from_derivatives(
    positions: ArrayLike,
    velocities: ArrayLike,
    accelerations: ArrayLike,
    radius_max: float | None = None,
    clip_percentile: float = 95.0,
) -> Curvature:
    """Curvature, radius and centres of curvature from derivatives, Eqs. (4)-(5).

    Parameters
    ----------
    positions : array_like, shape (n, 3) or (n, 2)
        Points y (m); 2-D points are padded with z = 0.
    velocities : array_like, shape (n, 3) or (n, 2)
        y' (m/s).
    accelerations : array_like, shape (n, 3) or (n, 2)
        y'' (m/s^2).
    radius_max : float, optional
        Clip level for R (m). None: the ``clip_percentile`` percentile of the finite radii
        (those where kappa > 0); if no radius is finite (a straight line), the diagonal of the
        points' bounding box (1 m if that is 0).
    clip_percentile : float
        Percentile in [0, 100] used when ``radius_max`` is None.

    Returns
    -------
    Curvature

    Raises
    ------
    InvalidInputError
        On mismatched shapes, NaN/inf, or a non-positive ``radius_max``.
    """
    y = _as_trajectory(positions, "positions")
    if len(y) == 0:
        raise InvalidInputError("positions holds no points")
    v = _as_trajectory(velocities, "velocities", len(y))
    a = _as_trajectory(accelerations, "accelerations", len(y))
    pct = as_nonnegative_float(clip_percentile, "clip_percentile")
    if pct > 100:
        raise InvalidInputError(f"clip_percentile must be in [0, 100], got {clip_percentile}")

    binormals = np.cross(v, a)
    speed = np.linalg.norm(v, axis=1)
    cross_norm = np.linalg.norm(binormals, axis=1)
    moving = speed > _REST_FRACTION * speed.max() if speed.max() > 0 else np.zeros(len(y), bool)
    defined = moving & (cross_norm > 0)
    kappa = np.zeros(len(y))
    kappa[defined] = cross_norm[defined] / speed[defined] ** 3

    with np.errstate(over="ignore"):  # a subnormal kappa has an infinite radius: clipped
        finite_r = 1.0 / kappa[defined]
    finite_r = finite_r[np.isfinite(finite_r)]
    if radius_max is None:
        if finite_r.size:
            radius_max = float(np.percentile(finite_r, pct))
        else:
            radius_max = float(np.linalg.norm(np.ptp(y, axis=0))) or 1.0
    elif not (np.isfinite(radius_max) and radius_max > 0):
        raise InvalidInputError(f"radius_max must be finite and > 0, got {radius_max!r}")
    radius_max = float(radius_max)
    radius = np.full(len(y), radius_max)
    with np.errstate(over="ignore"):
        radius[defined] = np.minimum(1.0 / kappa[defined], radius_max)

    # Principal normal (y' x y'') x y' is the part of y'' orthogonal to y' (times |y'|^2).
    normals = np.zeros_like(y)
    # From unit vectors, so a tiny binormal cannot underflow to a 0 / 0.
    perp = np.cross(binormals[defined] / cross_norm[defined, None],
                    v[defined] / speed[defined, None])
    normals[defined] = perp / np.linalg.norm(perp, axis=1, keepdims=True)
    centers = y + radius[:, None] * normals
    return Curvature(kappa, radius, centers, normals, binormals, radius_max)


def curvature_from_samples(
    times: ArrayLike,
    positions: ArrayLike,
    radius_max: float | None = None,
    clip_percentile: float = 95.0,
) -> Curvature:
    """Curvature of sampled data, derivatives by finite differences (Eq. (7)), then Eqs. (4)-(5).

    Derivatives use ``numpy.gradient`` with the actual ``times`` (second-order accurate in the
    interior and at the ends), which is more accurate than the one-sided difference of Eq. (7).

    Parameters
    ----------
    times : array_like, shape (n,)
        Strictly increasing sample times (s), n >= 3.
    positions : array_like, shape (n, 3) or (n, 2)
        Sampled points (m).
    radius_max, clip_percentile
        As in :func:`curvature_from_derivatives`.

    Returns
    -------
    Curvature
    """
    y = _as_trajectory(positions, "positions")
    if len(y) < 3:
        raise InvalidInputError(f"positions needs at least 3 points for curvature, got {len(y)}")
    t = as_increasing_times(times, "times", n=len(y))
    v = np.gradient(y, t, axis=0, edge_order=2)
    a = np.gradient(v, t, axis=0, edge_order=2)
    return curvature_from_derivatives(y, v, a, radius_max, clip_percentile)
