"""Writhe segments of a mean trajectory (Sect. 3.2, Algorithms 1-2, Eqs. (19)-(21)).

Pipeline: the filtration of R(t) gives cut candidates (:mod:`model.filtration`); every
contiguous part between two boundaries gets a plane (Algorithm 1, below); the cuts minimizing
h(p) = D(p)(1 + #p/M) are found exactly (:mod:`model.partition`); each chosen part yields one
segment through its mean centre of curvature along its plane normal (Eq. (21)).

Per part (Algorithm 1): k-means with k = 2 (scikit-learn) on the part's centres of curvature;
the larger cluster is kept, the other holds the outliers near transitions (centres of almost
straight stretches fly far away). A plane is fitted by SVD to the part's trajectory points plus
the kept centres; D is the sum of squared distances of the trajectory points only.

Zero cuts (a single curling region, or a straight line) give one segment, not an error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from sklearn.cluster import KMeans
from threadpoolctl import threadpool_limits

from model.errors import InvalidInputError

from ._validation import as_finite_array, as_points, as_positive_int, check_rng
from .curvature import Curvature
from .filtration import Filtration, filtration_candidates
from .partition import Partition, part_cost_table, partition_dp

__all__ = ["PartPlane", "SegmentDiscovery", "fit_part_plane", "writhe_segment", "find_segments"]

# Below this many centres a part has no meaningful outliers: k-means is skipped.
_MIN_KMEANS = 4
# Residuals below this fraction of the trajectory's total scatter are rounding (planar curve).
_RESIDUAL_RTOL = 1e-12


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
        Which of the part's centres of curvature are in the dominant k-means cluster.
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


@dataclass(frozen=True)
class SegmentDiscovery:
    """Segments of a mean trajectory, with every intermediate result for plots.

    Attributes
    ----------
    positions : ndarray, shape (n_steps, 3)
        The trajectory (m); 2-D input padded with z = 0.
    radius : ndarray, shape (n_steps,)
        Clipped radius of curvature R(t) (m).
    centers : ndarray, shape (n_steps, 3)
        Centres of curvature (m).
    filtration : Filtration
        Levels, threshold and candidates (with persistence).
    part_costs : ndarray, shape (M + 2, M + 2)
        Residual D_j of every candidate part (boundary i to boundary j), see
        :func:`model.partition.part_cost_table`.
    partition : Partition
        Chosen cuts (boundary numbers), h, D and D_k per number of cuts.
    cut_indices : ndarray of int, shape (n_cuts,)
        Sample indices of the chosen cuts.
    planes : tuple of PartPlane
        One plane per part.
    segments : ndarray, shape (n_segments, 2, 3)
        Writhe segments (m), Eq. (21); n_segments = n_cuts + 1.
    total_turning : float
        Sum of the turning angles (rad) of the polyline: ~0 for a straight line.
    """

    positions: np.ndarray
    radius: np.ndarray
    centers: np.ndarray
    filtration: Filtration
    part_costs: np.ndarray
    partition: Partition
    cut_indices: np.ndarray
    planes: tuple[PartPlane, ...]
    segments: np.ndarray
    total_turning: float


def _dominant_cluster(centers: np.ndarray, seed: int, scale: float) -> np.ndarray:
    """Boolean mask of the larger of two k-means clusters of ``centers`` (ties: label 0)."""
    mask = np.ones(len(centers), dtype=bool)
    if len(centers) < _MIN_KMEANS or np.ptp(centers, axis=0).max() <= 1e-9 * scale:
        return mask  # too few, or all centres coincide: nothing to drop
    labels = KMeans(n_clusters=2, n_init=1, random_state=seed).fit_predict(centers)
    return labels == np.argmax(np.bincount(labels, minlength=2))


def fit_part_plane(
    points: ArrayLike,
    centers: ArrayLike,
    binormals: ArrayLike,
    seed: int,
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
    seed : int
        ``random_state`` of the k-means.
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
    if scale is None:
        scale = max(float(np.ptp(p, axis=0).max()), np.finfo(float).tiny)
    dominant = _dominant_cluster(c, seed, scale)
    fitted = np.vstack([p, c[dominant]])
    centroid = fitted.mean(axis=0)
    normal = np.linalg.svd(fitted - centroid, full_matrices=False)[2][-1]
    if normal @ b.mean(axis=0) < 0:
        normal = -normal
    residual = float(np.sum(((p - centroid) @ normal) ** 2))
    return PartPlane(start, start + len(p) - 1, normal, centroid, dominant, residual)


def writhe_segment(
    centers: ArrayLike, dominant: ArrayLike, radius: ArrayLike, normal: ArrayLike
) -> np.ndarray:
    """Segment of one part, Eq. (21): ``[q - R/2 n, q + R/2 n]``.

    Parameters
    ----------
    centers : array_like, shape (n_points, 3)
        Centres of curvature (m) of the part.
    dominant : array_like of bool, shape (n_points,)
        Dominant-cluster mask; q is the mean of the dominant centres.
    radius : array_like, shape (n_points,)
        Clipped radii of curvature (m) of the part; R is their mean.
    normal : array_like, shape (3,)
        Unit plane normal n_j.

    Returns
    -------
    ndarray, shape (2, 3)
        Start and end point (m).
    """
    c = as_points(centers, "centers", min_points=1)
    mask = np.asarray(dominant, dtype=bool)
    q = c[mask].mean(axis=0)
    half = 0.5 * float(np.mean(as_finite_array(radius, "radius", ndim=1)))
    n = as_finite_array(normal, "normal", ndim=1, last=3)
    return np.stack([q - half * n, q + half * n])


def _total_turning(p: np.ndarray) -> float:
    d = np.diff(p, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 0]
    if len(d) < 2:
        return 0.0
    # atan2(|a x b|, a . b) keeps its precision for nearly parallel edges, unlike arccos.
    cross = np.linalg.norm(np.cross(d[:-1], d[1:]), axis=1)
    return float(np.sum(np.arctan2(cross, np.sum(d[:-1] * d[1:], axis=1))))


def find_segments(
    positions: ArrayLike,
    curvature: Curvature,
    *,
    rng: np.random.Generator,
    n_levels: int = 100,
    margin: int = 3,
) -> SegmentDiscovery:
    """Writhe segments of a mean trajectory (Sect. 3.2, Algorithm 2, Eqs. (17)-(21)).

    Parameters
    ----------
    positions : array_like, shape (n_steps, 3) or (n_steps, 2)
        Mean decontextualized trajectory Y* (m); 2-D is padded with z = 0.
    curvature : model.curvature.Curvature
        Its curvature: ``radius`` (n_steps,), ``centers`` and ``binormals`` (n_steps, 3).
    rng : numpy.random.Generator
        Draws the single ``random_state`` shared by every part's k-means.
    n_levels : int, default 100
        Filtration levels.
    margin : int, default 3
        Minimum samples between a cut and either end of the trajectory.

    Returns
    -------
    SegmentDiscovery
    """
    p = as_points(positions, "positions", min_points=2 * margin + 1)
    n = len(p)
    radius = as_finite_array(curvature.radius, "curvature.radius", ndim=1)
    centers = as_points(curvature.centers, "curvature.centers")
    binormals = as_points(curvature.binormals, "curvature.binormals")
    if not len(radius) == len(centers) == len(binormals) == n:
        raise InvalidInputError(
            f"curvature has {len(radius)} samples but positions has {n}; evaluate both on "
            "the same time grid"
        )
    seed = int(check_rng(rng).integers(2**31 - 1))
    n_levels = as_positive_int(n_levels, "n_levels", minimum=2)
    filt = filtration_candidates(radius, n_levels=n_levels, margin=margin)
    bounds = np.concatenate([[0], filt.indices, [n - 1]]).astype(int)
    scale = max(float(np.ptp(p, axis=0).max()), np.finfo(float).tiny)

    fitted: dict[tuple[int, int], PartPlane] = {}

    def plane(i: int, j: int) -> PartPlane:
        if (i, j) not in fitted:
            a, b = bounds[i], bounds[j] + 1
            fitted[i, j] = fit_part_plane(
                p[a:b], centers[a:b], binormals[a:b], seed, start=a, scale=scale
            )
        return fitted[i, j]

    # Parts hold a few hundred centres: OpenMP threads in k-means cost more than they save.
    with threadpool_limits(limits=1, user_api="openmp"):
        table = part_cost_table(len(filt.candidates), lambda i, j: plane(i, j).residual)
    scatter = float(np.sum((p - p.mean(axis=0)) ** 2))
    part = partition_dp(table, tol=_RESIDUAL_RTOL * scatter)
    chosen = (0, *part.cuts, len(bounds) - 1)
    planes = tuple(plane(i, j) for i, j in zip(chosen[:-1], chosen[1:], strict=True))
    segments = np.stack(
        [
            writhe_segment(
                centers[pl.start : pl.stop + 1],
                pl.dominant,
                radius[pl.start : pl.stop + 1],
                pl.normal,
            )
            for pl in planes
        ]
    )
    return SegmentDiscovery(
        positions=p,
        radius=radius,
        centers=centers,
        filtration=filt,
        part_costs=table,
        partition=part,
        cut_indices=bounds[list(part.cuts)],
        planes=planes,
        segments=segments,
        total_turning=_total_turning(p),
    )
