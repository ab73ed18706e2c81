"""The writhe segment of one part of a trajectory (Sect. 3.2, Eq. (21)), placed clear of the paths.

A segment runs through the mean dominant centre of curvature of its part, along the part's plane
normal, as long as the mean radius of its dominant points. The demonstrations must not cross it:
a path passing through a segment makes its writhe jump by 1/2 (docs/design.md, "Segment
discovery"), so :func:`place_segment` splits the dominant centres again while that keeps the
segment clearer of the paths.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array, as_points
from .errors import InvalidInputError
from .part_planes import PartPlane
from .two_means import TwoMeans

__all__ = ["place_segment", "segment_clearance", "writhe_segment"]


def writhe_segment(
    centers: ArrayLike, dominant: ArrayLike, radius: ArrayLike, normal: ArrayLike
) -> np.ndarray:
    """Segment of one part, Eq. (21): ``[q - R/2 n, q + R/2 n]``.

    Parameters
    ----------
    centers : array_like, shape (n_points, 3)
        Centres of curvature (m) of the part.
    dominant : array_like of bool, shape (n_points,)
        Dominant-cluster mask (at least one True); q is the mean of the dominant centres.
    radius : array_like, shape (n_points,)
        Radii of curvature (m) of the part; R is the mean over the dominant points.
    normal : array_like, shape (3,)
        Unit plane normal n_j.

    Returns
    -------
    ndarray, shape (2, 3)
        Start and end point (m).
    """
    c = as_points(centers, "centers", min_points=1)
    mask = np.asarray(dominant, dtype=bool)
    if mask.shape != (len(c),) or not mask.any():
        raise InvalidInputError("dominant must mark at least one of the centres")
    q = c[mask].mean(axis=0)
    half = 0.5 * float(np.mean(as_finite_array(radius, "radius", ndim=1)[mask]))
    n = as_finite_array(normal, "normal", ndim=1, last=3)
    return np.stack([q - half * n, q + half * n])


def segment_clearance(seg: np.ndarray, points: np.ndarray) -> float:
    """Smallest distance (m) of ``points`` (k, 3) to the segment ``seg`` (2, 3)."""
    a, ab = seg[0], seg[1] - seg[0]
    t = np.clip((points - a) @ ab / max(float(ab @ ab), np.finfo(float).tiny), 0.0, 1.0)
    return float(np.min(np.linalg.norm(points - (a + t[:, None] * ab), axis=1)))


def place_segment(pl: PartPlane, p, centers, radius, scale: float, paths: np.ndarray, seed: int,
             n_init: int) -> np.ndarray:
    """Eq. (21) for one part, placed clear of the paths its writhe is taken of.

    A part without curling points (straight) is centred on itself. Otherwise the segment goes
    through the mean dominant centre. If a path passes closer to it than a quarter of its
    length R -- the centres came from bends on both sides of the path, as at the apex of a
    there-and-back motion, and demonstrations crossing the segment would make their writhe
    jump by 1/2 -- the dominant centres are split in two again and the cluster whose segment
    keeps the larger share of R clear is kept, as long as that improves.
    """
    sl = slice(pl.start, pl.stop + 1)
    if not pl.dominant.any():
        q = p[sl].mean(axis=0)
        return np.stack([q - 0.5 * scale * pl.normal, q + 0.5 * scale * pl.normal])

    def placed(mask):
        seg = writhe_segment(centers[sl], mask, radius[sl], pl.normal)
        return segment_clearance(seg, paths) / float(radius[sl][mask].mean()), seg

    mask = pl.dominant.copy()
    clear, seg = placed(mask)
    while clear < 0.25 and mask.sum() >= 2:
        idx = np.flatnonzero(mask)
        labels = TwoMeans(n_init=n_init, random_state=seed).fit_predict(centers[sl][idx])
        options = []
        for k in (0, 1):
            sub = np.zeros_like(mask)
            sub[idx[labels == k]] = True
            options.append((*placed(sub), sub))
        best = max(options, key=lambda o: o[0])
        if best[0] <= clear:
            break
        clear, seg, mask = best
    return seg
