"""Demonstrations that curl about known axes: the oracle of the segment-discovery tests.

A path is a chain of circular turns; turn k rotates through ``angle`` about the unit axis a_k with
radius r_k. At a *smooth* junction the tangent is continuous and the next axis is the previous one
rotated about the tangent by 70-110 degrees (either sense), so it is perpendicular to the
tangent, as an axis of a tangent-continuous turn must be. At a *cornered* junction the tangent
first jumps by 60-100 degrees within the previous turn's plane, then the axis is rotated the same
way about the new tangent. Consecutive axes are therefore 70-110 degrees apart.

Each demonstration draws its own radii (x exp(0.1 N(0, 1))) -- the axes do not depend on them --
is rotated by a few degrees, scaled by a few percent and moved by a centimetre, and is traversed
from rest to rest: one minimum-jerk profile over the whole path when the junctions are smooth,
one per turn (the hand stops at each corner) when they are cornered. White noise is added to the
recorded points. The true axes are those of the unrotated path (the rotations have zero mean).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def _min_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def _axes_and_turns(n_turns: int, cornered: bool, rng: np.random.Generator):
    """Axes, tangent jumps and start tangent of a path (shared by all its demonstrations)."""
    axis, tangent = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    angle = 1.3 * np.pi
    axes, jumps = [axis], []
    for _ in range(n_turns - 1):
        tangent = Rotation.from_rotvec(axis * angle).apply(tangent)
        jump = np.deg2rad(rng.uniform(60, 100)) * rng.choice([-1, 1]) if cornered else 0.0
        tangent = Rotation.from_rotvec(axis * jump).apply(tangent)
        phi = np.deg2rad(rng.uniform(70, 110)) * rng.choice([-1, 1])
        axis = Rotation.from_rotvec(tangent * phi).apply(axis)
        axes.append(axis)
        jumps.append(jump)
    return np.array(axes), jumps, angle


def _path(axes, jumps, angle, radii, n_fine=400):
    """Fine points of the chain of turns and the index where each turn ends."""
    tangent, p = np.array([1.0, 0.0, 0.0]), np.zeros(3)
    points, ends = [p], []
    for k, (axis, r) in enumerate(zip(axes, radii, strict=True)):
        if k:
            tangent = Rotation.from_rotvec(axes[k - 1] * jumps[k - 1]).apply(tangent)
        centre = p + r * np.cross(axis, tangent)
        th = np.linspace(0.0, angle, n_fine)[1:]
        arc = centre + Rotation.from_rotvec(np.outer(th, axis)).apply(p - centre)
        points.extend(arc)
        ends.append(len(points) - 1)
        p, tangent = arc[-1], Rotation.from_rotvec(axis * angle).apply(tangent)
    return np.array(points), ends


def curling_demos(
    n_turns: int,
    cornered: bool,
    n_demos: int,
    noise: float,
    rng: np.random.Generator,
    n_steps: int = 200,
    rest: float = 0.06,
) -> tuple[np.ndarray, np.ndarray]:
    """``n_demos`` demonstrations of one random path of ``n_turns`` turns (module docstring).

    Parameters
    ----------
    n_turns : int
        Turns about different axes (1, 2, 3, ...).
    cornered : bool
        Tangent corners (with a stop) at the junctions instead of smooth ones.
    n_demos : int
    noise : float
        Standard deviation (m) of the white noise on each coordinate.
    rng : numpy.random.Generator
    n_steps : int
        Samples per demonstration (time uniform over [0, 1] s).
    rest : float
        Fraction of the duration spent at rest at each end.

    Returns
    -------
    demos : ndarray, shape (n_demos, n_steps, 3)
        Positions (m); turns of radius ~6 cm.
    axes : ndarray, shape (n_turns, 3)
        The unit axis of each turn, in the order the path makes them, oriented so that the
        turn is counter-clockwise about it.
    """
    axes, jumps, angle = _axes_and_turns(n_turns, cornered, rng)
    tau = np.linspace(0.0, 1.0, n_steps)
    u = np.clip((tau - rest) / (1.0 - 2.0 * rest), 0.0, 1.0)
    out = np.empty((n_demos, n_steps, 3))
    for k in range(n_demos):
        radii = 0.06 * np.exp(0.1 * rng.standard_normal(n_turns))
        pts, ends = _path(axes, jumps, angle, radii)
        pts = Rotation.from_rotvec(np.deg2rad(3.0) * rng.standard_normal(3)).apply(pts)
        pts = pts * np.exp(0.05 * rng.standard_normal()) + 0.01 * rng.standard_normal(3)
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
        if cornered:
            knots = arc[[0, *ends]]
            piece = np.minimum((u * n_turns).astype(int), n_turns - 1)
            s = knots[piece] + np.diff(knots)[piece] * _min_jerk(u * n_turns - piece)
        else:
            s = arc[-1] * _min_jerk(u)
        y = np.column_stack([np.interp(s, arc, pts[:, d]) for d in range(3)])
        out[k] = y + noise * rng.standard_normal(y.shape)
    return out, axes
