"""The plane of one part of a trajectory and its residual (Sect. 3.2, Algorithm 1, D of Eq. (20)).

The part's centres of curvature go to a k-means with k = 2; the larger cluster is kept, the other
holds the outliers near transitions (centres of almost straight stretches fly far away) -- unless
the two clusters are not separated, when all centres are kept (:func:`dominant_cluster`). A plane
is fitted by SVD to the part's trajectory points plus the kept centres; D_j is the sum of squared
distances of the trajectory points only. Which centres may enter at all is decided by the caller
(:func:`model.segments.find_segments`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array, as_points
from .errors import InvalidInputError
from .two_means import TwoMeans

__all__ = ["PartPlane", "dominant_cluster", "fit_part_plane"]

# Below this many centres a part has no meaningful outliers: k-means is skipped.
_MIN_KMEANS = 4
# Two k-means clusters are separated when at most this fraction of the scatter is left within
# them (a uniform segment of centres split in two keeps 1/4, a Gaussian cloud more).
_SEPARATED = 0.2


@dataclass(frozen=True)
class PartPlane:
    """Plane fitted to one part of a trajectory (Algorithm 1).

    Attributes
    ----------
    start, stop : int
        First and last sample index of the part (both included).
    normal : ndarray, shape (3,)
        Unit plane normal, oriented along the part's mean binormal (when it is not ~0).
    centroid : ndarray, shape (3,)
        Centroid (m) of the fitted points (trajectory points plus dominant centres).
    dominant : ndarray of bool, shape (stop - start + 1,)
        Which of the part's points have their centre of curvature in the dominant k-means
        cluster (only curling points can).
    residual : float
        D_j of Eq. (20): sum of squared distances (m^2) of the part's trajectory points to
        the plane.
    """

    start: int
    stop: int
    normal: np.ndarray
    centroid: np.ndarray
    dominant: np.ndarray
    residual: float


def dominant_cluster(
    centers: ArrayLike, *, seed: int, n_init: int = 10, scale: float = 1.0, kmeans: type = TwoMeans
) -> np.ndarray:
    """Boolean mask of the larger of two k-means clusters of ``centers`` (Algorithm 1).

    All centres are kept when the two clusters are not separated: when the split leaves more
    than ``_SEPARATED`` of the centres' scatter within the clusters, the centres form one cloud,
    and which half of it would be "dominant" is decided by rounding and by the seed. Clusters of
    equal size: the one holding the first centre.

    Parameters
    ----------
    centers : array_like, shape (n, 3)
    seed : int
        ``random_state`` of the k-means.
    n_init : int, default 10
        k-means restarts.
    scale : float, default 1
        Length (m) below which all centres count as one point.
    kmeans : type, default :class:`~model.two_means.TwoMeans`
        A k-means estimator taking ``n_init`` and ``random_state`` (``n_clusters=2`` too if it
        accepts it, e.g. ``sklearn.cluster.KMeans``, the plain path the fast one is tested
        against).
    """
    c = as_finite_array(centers, "centers", ndim=2)
    mask = np.ones(len(c), dtype=bool)
    if len(c) < _MIN_KMEANS or np.ptp(c, axis=0).max() <= 1e-9 * scale:
        return mask  # too few, or all centres coincide: nothing to drop
    kw = {"n_clusters": 2} if kmeans is not TwoMeans else {}
    km = kmeans(n_init=n_init, random_state=seed, **kw).fit(c)
    if km.inertia_ > _SEPARATED * float(np.sum((c - c.mean(axis=0)) ** 2)):
        return mask
    counts = np.bincount(km.labels_, minlength=2)
    big = km.labels_[0] if counts[0] == counts[1] else np.argmax(counts)
    return km.labels_ == big


def fit_part_plane(
    points: ArrayLike,
    centers: ArrayLike,
    binormals: ArrayLike,
    *,
    curling: ArrayLike | None = None,
    seed: int = 0,
    n_init: int = 10,
    start: int = 0,
    scale: float | None = None,
) -> PartPlane:
    """Plane and residual D_j of one part (Algorithm 1, D of Eq. (20)): k-means, SVD plane.

    Parameters
    ----------
    points : array_like, shape (n_points, 3)
        Trajectory points (m) of the part.
    centers : array_like, shape (n_points, 3)
        Their centres of curvature (m).
    binormals : array_like, shape (n_points, 3)
        Their binormals ydot x yddot, used only to orient the normal.
    curling : array_like of bool, shape (n_points,), optional
        Which centres may enter the fit (default all).
    seed : int, default 0
        ``random_state`` of the k-means.
    n_init : int, default 10
        k-means restarts.
    start : int, default 0
        Sample index of the part's first point (recorded in the result).
    scale : float, optional
        Length scale (m) for the "all centres coincide" test; default: the points' extent.

    Returns
    -------
    PartPlane
    """
    p = as_points(points, "points", min_points=2)
    c = as_points(centers, "centers")
    b = as_points(binormals, "binormals")
    if not len(p) == len(c) == len(b):
        raise InvalidInputError(
            f"points, centers and binormals must have equal lengths, got "
            f"{len(p)}, {len(c)}, {len(b)}"
        )
    use = np.ones(len(p), bool) if curling is None else np.asarray(curling, dtype=bool)
    if use.shape != (len(p),):
        raise InvalidInputError(f"curling must have shape ({len(p)},), got {use.shape}")
    if scale is None:
        scale = max(float(np.ptp(p, axis=0).max()), np.finfo(float).tiny)
    dominant = np.zeros(len(p), dtype=bool)
    idx = np.flatnonzero(use)
    if idx.size:
        dominant[idx] = dominant_cluster(c[idx], seed=seed, n_init=n_init, scale=scale)
    fitted = np.vstack([p, c[dominant]])
    centroid = fitted.mean(axis=0)
    normal = np.linalg.svd(fitted - centroid, full_matrices=False)[2][-1]
    if normal @ b.mean(axis=0) < 0:
        normal = -normal
    residual = float(np.sum(((p - centroid) @ normal) ** 2))
    return PartPlane(start, start + len(p) - 1, normal, centroid, dominant, residual)
