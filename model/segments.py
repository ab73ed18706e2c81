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
   (the demonstrations must not cross it, or their writhe jumps by 1/2;
   :func:`model.segment_placement.place_segment`).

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
from .segment_placement import place_segment, writhe_segment
from .segment_profile import binormal_turning, rest_window, total_turning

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
        segment is kept clear of them (default: clear of ``positions``), see
        :func:`model.segment_placement.place_segment`.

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

    a0, a1 = rest_window(fields["speed"], rest_speed, 2 * margin + 1)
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
    segments = np.stack([place_segment(pl, p, centers, radius, scale, paths, seed, n_init)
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
        total_turning=total_turning(p),
    )
