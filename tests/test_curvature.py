"""Curvature, radius and centres of curvature (Eqs. (4)-(7)) against closed forms."""

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from model.curvature import curvature_from_derivatives, curvature_from_samples
from model.errors import InvalidInputError
from model.promp import ProMP


def uneven_times(n, duration, seed):
    rng = np.random.default_rng(seed)
    steps = rng.uniform(0.5, 1.5, n - 1)
    return np.concatenate([[0.0], np.cumsum(steps)]) * duration / steps.sum()


def helix(t, a, c, omega=1.0):
    """Helix a (cos wt, sin wt) + c w t z and its first two time derivatives."""
    p = omega * t
    pos = np.c_[a * np.cos(p), a * np.sin(p), c * p]
    vel = omega * np.c_[-a * np.sin(p), a * np.cos(p), np.full_like(p, c)]
    acc = omega**2 * np.c_[-a * np.cos(p), -a * np.sin(p), np.zeros_like(p)]
    return pos, vel, acc


def test_circle_from_samples_in_a_tilted_plane():
    r, centre = 0.25, np.array([0.4, -0.1, 0.8])
    R = Rotation.from_rotvec([0.3, -0.7, 0.2]).as_matrix()
    t = uneven_times(800, 2.0, seed=0)
    phase = 2 * np.pi * t / 2.0 * 0.9  # 90% of a turn
    y = np.c_[r * np.cos(phase), r * np.sin(phase), np.zeros_like(t)] @ R.T + centre
    c = curvature_from_samples(t, y)
    np.testing.assert_allclose(c.kappa, 1 / r, rtol=2e-3)
    np.testing.assert_allclose(c.centers, np.broadcast_to(centre, y.shape), atol=1e-3 * r)
    # The principal normal points at the centre; the binormal along the plane normal.
    inward = (centre - y) / np.linalg.norm(centre - y, axis=1, keepdims=True)
    assert np.min(np.einsum("ij,ij->i", c.normals, inward)) > 1 - 1e-5
    b = c.binormals / np.linalg.norm(c.binormals, axis=1, keepdims=True)
    np.testing.assert_allclose(b, np.broadcast_to(R[:, 2], b.shape), atol=1e-4)
    assert c.radius_max == pytest.approx(np.percentile(1 / c.kappa, 95.0))


def test_helix_from_derivatives_is_exact():
    a, c_ = 0.2, 0.05
    t = np.linspace(0, 3, 50)
    pos, vel, acc = helix(t, a, c_, omega=2.0)
    c = curvature_from_derivatives(pos, vel, acc, radius_max=10.0)
    np.testing.assert_allclose(c.kappa, a / (a**2 + c_**2), rtol=1e-12)
    np.testing.assert_allclose(c.radius, (a**2 + c_**2) / a, rtol=1e-12)
    # Centres of curvature of a helix lie on the coaxial helix of radius c^2 / a.
    p = 2.0 * t
    ref = np.c_[-(c_**2 / a) * np.cos(p), -(c_**2 / a) * np.sin(p), c_ * p]
    np.testing.assert_allclose(c.centers, ref, atol=1e-12)


def test_helix_from_samples_and_paper_eq6_normal():
    a, c_ = 0.2, 0.05
    t = uneven_times(1500, 4.0, seed=1)
    pos, _, _ = helix(t, a, c_, omega=2.0)
    c = curvature_from_samples(t, pos)
    np.testing.assert_allclose(c.kappa, a / (a**2 + c_**2), rtol=2e-3)
    # Eq. (6): n = y' x (b x a) / |.| with a, b the backward and forward chords.
    chord_a, chord_b = pos[1:-1] - pos[:-2], pos[2:] - pos[1:-1]
    n6 = np.cross(np.gradient(pos, t, axis=0)[1:-1], np.cross(chord_b, chord_a))
    n6 /= np.linalg.norm(n6, axis=1, keepdims=True)
    assert np.min(np.einsum("ij,ij->i", c.normals[1:-1], n6)) > 1 - 1e-5


def test_curvature_of_a_promp_fitted_to_a_helix():
    a, c_ = 0.2, 0.05
    t = np.linspace(0, 1, 200)
    demos = [helix(t, a * s, c_ * s, omega=2 * np.pi)[0] for s in (0.99, 1.0, 1.01)]
    promp = ProMP(n_basis=25, ridge=1e-10).fit(np.stack(demos), t)
    c = promp.curvature(times=t)
    inner = slice(20, -20)  # the normalized RBFs flatten the derivatives at the phase ends
    np.testing.assert_allclose(c.kappa[inner], a / (a**2 + c_**2), rtol=2e-3)
    p = 2 * np.pi * t[inner]
    ref = np.c_[-(c_**2 / a) * np.cos(p), -(c_**2 / a) * np.sin(p), c_ * p]
    np.testing.assert_allclose(c.centers[inner], ref, atol=2e-3 * a)


def test_curvature_of_a_promp_fitted_to_a_planar_circle():
    r = 0.3
    t = np.linspace(0, 2, 150)
    demos = [np.c_[r * np.cos(np.pi * t + e), r * np.sin(np.pi * t + e)] for e in (0, 0.01)]
    # Negligible ridge: this checks the analytic-derivative curvature, not the ridge's bias
    # (the default ridge bends the first and last tenth by ~1.5%, see ProMP).
    promp = ProMP(n_basis=20, ridge=1e-10).fit(demos, [t, t])
    c = promp.curvature()
    assert c.centers.shape == (150, 3)
    np.testing.assert_allclose(c.kappa[15:-15], 1 / r, rtol=5e-3)
    np.testing.assert_allclose(c.centers[15:-15], 0.0, atol=5e-3 * r)


def test_straight_parts_and_rest_points_are_clipped_and_finite():
    t = np.linspace(0, 1, 101)
    # Starts at rest (y' = 0 at t = 0), then moves on a straight line.
    line = np.outer(t**2, [1.0, 2.0, -0.5])
    vel = np.outer(2 * t, [1.0, 2.0, -0.5])
    acc = np.outer(np.full_like(t, 2.0), [1.0, 2.0, -0.5])
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        c = curvature_from_derivatives(line, vel, acc)
        cs = curvature_from_samples(t, line)
    for res in (c, cs):
        assert np.all(np.isfinite(res.radius)) and np.all(np.isfinite(res.centers))
    assert np.all(c.kappa == 0.0) and np.all(c.normals == 0.0)
    np.testing.assert_allclose(c.centers, line)
    # No finite radius anywhere: the clip is the bounding-box diagonal of the points.
    assert c.radius_max == pytest.approx(np.linalg.norm([1.0, 2.0, 0.5]))
    assert np.all(c.radius == c.radius_max)


def test_explicit_radius_max_clips_and_2d_input_is_padded():
    t = np.linspace(0, 1, 60)
    y2 = np.c_[np.cos(t), np.sin(t)]  # radius 1
    c = curvature_from_samples(t, y2, radius_max=0.5)
    assert c.radius_max == 0.5 and np.all(c.radius == 0.5)
    np.testing.assert_allclose(c.kappa, 1.0, rtol=1e-3)
    assert c.centers.shape == (60, 3) and np.all(c.centers[:, 2] == 0.0)


@pytest.mark.parametrize(
    ("times", "positions", "kw", "match"),
    [
        (np.arange(5.0), np.ones((4, 3)), {}, "times"),
        (np.arange(5.0), np.ones((5, 4)), {}, "last axis"),
        (np.array([0.0, 1.0, 1.0, 2.0]), np.ones((4, 3)), {}, "strictly increasing"),
        (np.arange(4.0), np.where(np.eye(4, 3) > 0, np.nan, 0.0), {}, "NaN"),
        (np.arange(2.0), np.ones((2, 3)), {}, "at least 3"),
        (np.arange(4.0), np.random.default_rng(0).normal(size=(4, 3)), {"radius_max": 0.0},
         "radius_max"),
        (np.arange(4.0), np.random.default_rng(0).normal(size=(4, 3)),
         {"clip_percentile": 101.0}, "clip_percentile"),
    ],
)
def test_bad_input_raises(times, positions, kw, match):
    with pytest.raises(InvalidInputError, match=match):
        curvature_from_samples(times, positions, **kw)


def test_mismatched_derivatives_raise():
    with pytest.raises(InvalidInputError, match="velocities"):
        curvature_from_derivatives(np.ones((5, 3)), np.ones((4, 3)), np.ones((5, 3)))
