"""Profiles along a trajectory that segment discovery cuts on (Sect. 3.2; docs/design.md,
"Segment discovery").

The turning rate of the unit binormal (where the osculating plane turns: a corner of the tangent
is a *dip* of the radius of curvature, so R alone misses it), the total turning of a polyline
(~0 for a straight line, which curls around nothing) and the window of samples between the rests
at both ends (where the curvature is undefined and its centres are noise).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array

__all__ = ["binormal_turning", "rest_window", "total_turning"]


def total_turning(p: np.ndarray) -> float:
    """Sum of the turning angles (rad) of the polyline ``p`` (n, 3) between its nonzero edges."""
    d = np.diff(p, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 0]
    if len(d) < 2:
        return 0.0
    # atan2(|a x b|, a . b) keeps its precision for nearly parallel edges, unlike arccos.
    cross = np.linalg.norm(np.cross(d[:-1], d[1:]), axis=1)
    return float(np.sum(np.arctan2(cross, np.sum(d[:-1] * d[1:], axis=1))))


def rest_window(speed: np.ndarray, rest_speed: float, min_len: int) -> tuple[int, int]:
    """``(start, stop)``: the samples between the rest before the motion and the rest after it.

    Rest: ``speed`` (n,) below ``rest_speed`` times its peak; the whole range when the window
    would be shorter than ``min_len`` samples.
    """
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
