"""Writhe segments of a mean trajectory (Sect. 3.2, Algorithms 1-2, Eqs. (19)-(21)).

The paper's pipeline, made to find curling axes (docs/design.md, "Segment discovery"):

1. Rest is trimmed. Before the motion gets going and after it settles (speed below
   ``rest_speed`` times the peak speed) the curvature is undefined and its centres are noise.
2. Candidates (:mod:`model.filtration`): peaks of the radius of curvature R(t), filtered on a log
   scale (where the trajectory straightens out between two curls), and peaks of the turning rate
   of the unit binormal (where the osculating plane turns, e.g. at a corner of the tangent,
   which is a *dip* of R). Both use the paper's levels and mean + std threshold.
3. Every contiguous part between two boundaries gets a plane (Algorithm 1, below) and its
   residual D_j; the dynamic programme of :mod:`model.partition` gives the best cuts for every
   number of cuts k and their residual D_k (Eq. (19)).
4. How many cuts: the fewest whose RMS distance of the points to their planes, sqrt(D_k / n), is
   at most ``tolerance`` times the RMS size l of the motion (its RMS distance from its centroid),
   :func:`~model.partition.partition_fewest`. A cut has to make the parts flat to pay.
5. Each part yields one segment through its mean dominant centre of curvature, along its plane
   normal, as long as the mean radius of its dominant points (Eq. (21)), kept clear of the path
   (the demonstrations must not cross it, or their writhe jumps by 1/2; see ``_segment``).

Per part (Algorithm 1, :mod:`model.part_planes`): the centres of curvature of the part's
*curling* points (R <= l and not
near a stop; a centre farther away than the motion is large belongs to a nearly straight
stretch, curls around nothing, and pulled the planes of nearly planar motions off by 10-30 % of
their size; near a stop the curvature is undefined) go to a k-means with k = 2 (``n_init``
restarts, so the dominant cluster does not depend on the seed; :class:`~model.two_means.TwoMeans`,
tested equal to scikit-learn's KMeans); the larger cluster is kept, the other holds the outliers
near transitions, unless the two are not separated (then all centres are kept, see
:func:`dominant_cluster`). A plane is fitted by SVD to the part's trajectory points plus the kept
centres; D_j is the sum of squared distances of the trajectory points only.

Zero cuts (a single curling region, a planar curve, a straight line) give one segment, not an
error.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike
from threadpoolctl import threadpool_limits

from ._validation import (
    as_finite_array,
    as_nonnegative_float,
    as_points,
    as_positive_float,
    as_positive_int,
    as_seed,
)
from .curvature import Curvature
from .errors import InvalidInputError
from .filtration import Candidate, Filtration, filtration_candidates
from .part_planes import PartPlane, fit_part_plane
from .partition import Partition, part_cost_table, partition_fewest
from .two_means import TwoMeans

__all__ = ["SegmentDiscovery", "binormal_turning", "find_segments", "writhe_segment"]

# The unit binormal turning by less than this (rad per sample) anywhere: a planar curve, whose
# turning profile is rounding noise and has no candidates.
_PLANAR_TURN = 1e-6


@dataclass(frozen=True)
class SegmentDiscovery:
    """Segments of a mean trajectory, with every intermediate result for plots.

    Sample indices refer to the whole trajectory (rest included).

    Attributes
    ----------
    positions : ndarray, shape (n_steps, 3)
        The trajectory (m); 2-D input padded with z = 0.
    radius : ndarray, shape (n_steps,)
        Radius of curvature R(t) = 1 / kappa (m), not clipped (finite: kappa is floored at
        1e-12 / l).
    turning : ndarray, shape (n_steps,)
        Turning rate of the unit binormal (rad per sample).
    centers : ndarray, shape (n_steps, 3)
        Centres of curvature y + min(R, l) n (m).
    curling : ndarray of bool, shape (n_steps,)
        Samples moving faster than ``rest_speed`` times the peak speed with R <= l, whose
        centres may enter the plane fits.
    window : tuple of int
        ``(start, stop)``: the samples between the rests, ``positions[start:stop]``.
    scale : float
        l, the RMS distance (m) of the window's points from their centroid.
    filtration : Filtration
        Of R on the log scale: levels (m), threshold and candidates (with persistence).
    turning_filtration : Filtration
        Of the binormal's turning rate (rad per sample); no candidates for a planar curve.
    candidates : ndarray of int, shape (M,)
        Both filtrations' candidates, merged (one per ``margin`` samples), increasing.
    part_costs : ndarray, shape (M + 2, M + 2)
        Residual D_j of every candidate part (boundary i to boundary j), see
        :func:`model.partition.part_cost_table`.
    partition : Partition
        Chosen cuts (boundary numbers), D and D_k per number of cuts, and the cuts reaching
        each D_k (``rule="fewest"``).
    tolerance : float
        The stopping rule's RMS residual budget, as a fraction of ``scale``.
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
    turning: np.ndarray
    centers: np.ndarray
    curling: np.ndarray
    window: tuple[int, int]
    scale: float
    filtration: Filtration
    turning_filtration: Filtration
    candidates: np.ndarray
    part_costs: np.ndarray
    partition: Partition
    tolerance: float
    cut_indices: np.ndarray
    planes: tuple[PartPlane, ...]
    segments: np.ndarray
    total_turning: float

    @property
    def rms_residual_per_k(self) -> np.ndarray:
        """sqrt(D_k / n) / l for k = 0..M cuts: the quantity the stopping rule compares."""
        n = self.window[1] - self.window[0]
        best = self.partition.best_residual_per_k
        return np.sqrt(np.maximum(best, 0.0) / n) / self.scale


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


def _total_turning(p: np.ndarray) -> float:
    d = np.diff(p, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 0]
    if len(d) < 2:
        return 0.0
    # atan2(|a x b|, a . b) keeps its precision for nearly parallel edges, unlike arccos.
    cross = np.linalg.norm(np.cross(d[:-1], d[1:]), axis=1)
    return float(np.sum(np.arctan2(cross, np.sum(d[:-1] * d[1:], axis=1))))


def _rest_window(speed: np.ndarray, rest_speed: float, min_len: int) -> tuple[int, int]:
    """Samples between the rest before the motion and the rest after it."""
    n, peak = len(speed), float(speed.max())
    if peak <= 0:
        return 0, n
    fast = np.flatnonzero(speed >= 0.5 * peak)
    slow = speed < rest_speed * peak
    before = np.flatnonzero(slow[: fast[0]])
    after = np.flatnonzero(slow[fast[-1] :])
    a0 = int(before[-1]) + 1 if before.size else 0
    a1 = int(fast[-1] + after[0]) if after.size else n
    return (a0, a1) if a1 - a0 >= min_len else (0, n)


def binormal_turning(binormals: ArrayLike) -> np.ndarray:
    """Turning rate of the unit binormal (rad per sample), the rotation of the osculating plane.

    The angle between consecutive unit binormals, atan2(|b_i x b_i+1|, b_i . b_i+1), averaged
    onto the samples. Where y' x y'' = 0 (an inflection, a straight stretch) the binormal is
    undefined and the last defined one is carried over, so a flip at an inflection shows as a
    turn of pi.

    Parameters
    ----------
    binormals : array_like, shape (n, 3)
        y' x y'' (any scale).

    Returns
    -------
    ndarray, shape (n,)
    """
    b = as_finite_array(binormals, "binormals", ndim=2, last=3)
    norm = np.linalg.norm(b, axis=1)
    defined = norm > 1e-12 * max(float(norm.max(initial=0.0)), np.finfo(float).tiny)
    if len(b) < 2 or not defined.any():
        return np.zeros(len(b))
    last = np.maximum.accumulate(np.where(defined, np.arange(len(b)), -1))
    last[last < 0] = int(np.flatnonzero(defined)[0])
    u = b[last] / norm[last, None]
    step = np.arctan2(np.linalg.norm(np.cross(u[:-1], u[1:]), axis=1),
                      np.sum(u[:-1] * u[1:], axis=1))
    return np.concatenate([step[:1], 0.5 * (step[:-1] + step[1:]), step[-1:]])


def _merge(a: tuple[Candidate, ...], b: tuple[Candidate, ...], margin: int) -> np.ndarray:
    """Indices of two candidate sets, increasing, at most one per ``margin`` samples."""
    out: list[int] = []
    for i in sorted({c.index for c in a} | {c.index for c in b}):
        if not out or i - out[-1] > margin:
            out.append(i)
    return np.array(out, dtype=int)


def _shift(filt: Filtration, offset: int) -> Filtration:
    return replace(
        filt,
        candidates=tuple(replace(c, index=c.index + offset) for c in filt.candidates),
        rejected=tuple(replace(c, index=c.index + offset) for c in filt.rejected),
    )


def find_segments(
    positions: ArrayLike,
    curvature: Curvature,
    *,
    random_state: int | np.random.Generator | None = None,
    n_levels: int = 100,
    margin: int = 3,
    tolerance: float = 0.08,
    rest_speed: float = 0.05,
    n_init: int = 10,
    demos: ArrayLike | None = None,
) -> SegmentDiscovery:
    """Writhe segments of a mean trajectory (Sect. 3.2, Algorithm 2, Eqs. (17)-(21)).

    Parameters
    ----------
    positions : array_like, shape (n_steps, 3) or (n_steps, 2)
        Mean decontextualized trajectory Y* (m); 2-D is padded with z = 0.
    curvature : model.curvature.Curvature
        Its curvature on the same samples: ``kappa``, ``normals``, ``binormals``, ``speed``.
    random_state : int, numpy.random.Generator or None
        Seeds the k-means (one seed shared by every part); None draws one from the OS. With
        ``n_init`` restarts the result does not depend on it (tested).
    n_levels : int, default 100
        Filtration levels.
    margin : int, default 3
        Minimum samples between a cut and either end of the moving window, and between two
        candidates.
    tolerance : float, default 0.08
        Stopping rule: the fewest cuts whose RMS point-to-plane distance is at most
        ``tolerance`` times the RMS size of the motion (module docstring, step 4).
    rest_speed : float, default 0.05
        Speeds below this fraction of the peak speed, before and after the motion, are rest.
    n_init : int, default 10
        k-means restarts per part.
    demos : array_like, shape (n_demos, n_steps, 3), optional
        The (decontextualized) demonstrations whose writhe the segments will measure; each
        segment is kept clear of them (default: clear of ``positions``), see ``_segment``.

    Returns
    -------
    SegmentDiscovery
    """
    p = as_points(positions, "positions", min_points=2 * margin + 1)
    n = len(p)
    fields = {
        name: as_finite_array(getattr(curvature, name), f"curvature.{name}")
        for name in ("kappa", "normals", "binormals", "speed")
    }
    if any(len(v) != n for v in fields.values()):
        raise InvalidInputError(
            f"curvature has {len(fields['kappa'])} samples but positions has {n}; evaluate "
            "both on the same time grid"
        )
    kappa, normals = fields["kappa"], as_points(fields["normals"], "curvature.normals")
    binormals = as_points(fields["binormals"], "curvature.binormals")
    seed = as_seed(random_state)
    n_levels = as_positive_int(n_levels, "n_levels", minimum=2)
    margin = as_positive_int(margin, "margin")
    tolerance = as_positive_float(tolerance, "tolerance")
    rest_speed = as_nonnegative_float(rest_speed, "rest_speed")
    n_init = as_positive_int(n_init, "n_init")

    a0, a1 = _rest_window(fields["speed"], rest_speed, 2 * margin + 1)
    pw = p[a0:a1]
    scale = float(np.sqrt(np.mean(np.sum((pw - pw.mean(axis=0)) ** 2, axis=1))))
    scale = max(scale, np.finfo(float).tiny)
    radius = 1.0 / np.maximum(kappa, 1e-12 / scale)
    turning = binormal_turning(binormals)
    # Near a stop (at the ends, or a touch in the middle) the curvature is undefined and its
    # "centres" lie on the path: a segment placed there is grazed by the demos.
    curling = (radius <= scale) & (fields["speed"] >= rest_speed * fields["speed"].max())
    curling[:a0] = curling[a1:] = False
    paths = p[a0:a1] if demos is None else as_finite_array(demos, "demos", ndim=3, last=(2, 3))
    if paths.shape[-1] == 2:
        paths = np.concatenate([paths, np.zeros(paths.shape[:-1] + (1,))], axis=-1)
    paths = paths.reshape(-1, 3)
    centers = p + np.minimum(radius, scale)[:, None] * normals

    filt = filtration_candidates(radius[a0:a1], n_levels, margin, log_scale=True)
    if turning[a0:a1].max() >= _PLANAR_TURN:
        filt_b = filtration_candidates(turning[a0:a1], n_levels, margin)
    else:
        filt_b = Filtration(np.empty(0), float(turning[a0:a1].max()), (), ())
    candidates = _merge(filt.candidates, filt_b.candidates, margin)
    bounds = np.concatenate([[0], candidates, [a1 - a0 - 1]]).astype(int) + a0

    fitted: dict[tuple[int, int], PartPlane] = {}

    def plane(i: int, j: int) -> PartPlane:
        if (i, j) not in fitted:
            lo, hi = bounds[i], bounds[j] + 1
            fitted[i, j] = fit_part_plane(
                p[lo:hi], centers[lo:hi], binormals[lo:hi], curling=curling[lo:hi],
                seed=seed, n_init=n_init, start=lo, scale=scale,
            )
        return fitted[i, j]

    # Parts hold a few hundred points: BLAS threads cost more than they save.
    with threadpool_limits(limits=1):
        table = part_cost_table(len(candidates), lambda i, j: plane(i, j).residual)
    part = partition_fewest(table, (tolerance * scale) ** 2 * (a1 - a0))
    chosen = (0, *part.cuts, len(bounds) - 1)
    planes = tuple(plane(i, j) for i, j in zip(chosen[:-1], chosen[1:], strict=True))
    segments = np.stack([_segment(pl, p, centers, radius, scale, paths, seed, n_init)
                         for pl in planes])
    return SegmentDiscovery(
        positions=p,
        radius=radius,
        turning=turning,
        centers=centers,
        curling=curling,
        window=(a0, a1),
        scale=scale,
        filtration=_shift(filt, a0),
        turning_filtration=_shift(filt_b, a0),
        candidates=candidates + a0,
        part_costs=table,
        partition=part,
        tolerance=tolerance,
        cut_indices=bounds[list(part.cuts)],
        planes=planes,
        segments=segments,
        total_turning=_total_turning(p),
    )


def _segment_clearance(seg: np.ndarray, points: np.ndarray) -> float:
    """Smallest distance (m) of ``points`` (k, 3) to the segment ``seg`` (2, 3)."""
    a, ab = seg[0], seg[1] - seg[0]
    t = np.clip((points - a) @ ab / max(float(ab @ ab), np.finfo(float).tiny), 0.0, 1.0)
    return float(np.min(np.linalg.norm(points - (a + t[:, None] * ab), axis=1)))


def _segment(pl: PartPlane, p, centers, radius, scale: float, paths: np.ndarray, seed: int,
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
        return _segment_clearance(seg, paths) / float(radius[sl][mask].mean()), seg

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
