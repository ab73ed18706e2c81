"""Writhe vectors (Algorithm 3) against the Biot-Savart closed form of a straight segment.

For a segment from A to B (unit direction u, length L), the GLI of Eq. (8) with a curve is the
line integral along the curve of the segment's Biot-Savart field,
B(p) = [(L - z) / sqrt(rho^2 + (L - z)^2) + z / sqrt(rho^2 + z^2)] / (4 pi rho) * (u x rho_hat),
z = (p - A).u, rho the distance to the segment's line. Integrated with scipy's quad along the
exact helix, it shares nothing with the polygon formula of model.writhe.
"""

import numpy as np
import pytest
from scipy.integrate import quad

from model.errors import InvalidInputError
from model.writhe_vector import chunk_bounds, chunk_writhe, writhe_vectors

PITCH = 0.05


def _helix(t):
    t = np.asarray(t, dtype=float)
    return np.stack([np.cos(t), np.sin(t), PITCH * t], axis=-1)


def _helix_dot(t):
    t = np.asarray(t, dtype=float)
    return np.stack([-np.sin(t), np.cos(t), PITCH + 0 * t], axis=-1)


def _biot_savart_gli(a, b, t0, t1):
    u = b - a
    length = np.linalg.norm(u)
    u = u / length

    def integrand(t):
        d = _helix(t) - a
        z = d @ u
        radial = d - z * u
        rho = np.linalg.norm(radial)
        field = (length - z) / np.hypot(rho, length - z) + z / np.hypot(rho, z)
        return field / (4 * np.pi * rho) * (np.cross(u, radial / rho) @ _helix_dot(t))

    return quad(integrand, t0, t1, limit=400, epsabs=1e-12)[0]


SEGMENTS = np.array(
    [
        [[0.1, -0.05, -0.3], [0.0, 0.1, 0.8]],  # close to the axis, tilted
        [[2.0, 0.0, 0.0], [2.0, 0.3, 1.0]],  # outside the helix
        [[0.0, 0.0, 1.0], [0.0, 0.0, -0.5]],  # reversed along the axis
    ]
)


def test_chunks_match_the_biot_savart_integral():
    t = np.linspace(0.0, 3 * np.pi, 1500)
    n_chunks = 7
    cw = chunk_writhe(_helix(t), SEGMENTS, n_chunks)
    assert cw.shape == (n_chunks, 3)
    bounds = chunk_bounds(len(t) - 1, n_chunks)
    for j, (a, b) in enumerate(SEGMENTS):
        ref = [_biot_savart_gli(a, b, t[bounds[i]], t[bounds[i + 1]]) for i in range(n_chunks)]
        np.testing.assert_allclose(cw[:, j], ref, rtol=1e-4, atol=1e-7)
        whole = _biot_savart_gli(a, b, t[0], t[-1])
        assert cw[:, j].sum() == pytest.approx(whole, rel=1e-4)
    # Counter-clockwise about +z: positive about the first, negative about the reversed one.
    assert cw[:, 0].sum() > 0.5 and cw[:, 2].sum() < -0.5


def test_layout_and_batch_agree_with_single_calls():
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 2 * np.pi, 120)
    trajs = _helix(t)[None] + 0.05 * rng.standard_normal((6, 120, 3))
    batch = writhe_vectors(trajs, SEGMENTS, 5)
    assert batch.shape == (6, 15)
    for k in range(6):
        cw = chunk_writhe(trajs[k], SEGMENTS, 5)
        np.testing.assert_allclose(batch[k], cw.ravel(), atol=1e-15)
        np.testing.assert_allclose(batch[k].reshape(5, 3)[2, 1], cw[2, 1], atol=1e-15)


def test_planar_input_is_padded_with_zero_height():
    t = np.linspace(0.0, 2 * np.pi, 80)
    xy = np.c_[np.cos(t), np.sin(t)]
    seg = np.array([[[0.0, 0.0, -5.0], [0.0, 0.0, 5.0]]])
    w2 = writhe_vectors(xy, seg, 4)
    w3 = writhe_vectors(np.c_[xy, np.zeros(80)], seg, 4)
    np.testing.assert_array_equal(w2, w3)
    # A closed circle about a long axis segment links it about once.
    assert w2.sum() == pytest.approx(1.0, abs=0.02)


def test_chunk_bounds_cover_all_edges_evenly():
    b = chunk_bounds(199, 10)
    assert b[0] == 0 and b[-1] == 199 and len(b) == 11
    assert np.ptp(np.diff(b)) <= 1


def test_bad_input():
    t = np.linspace(0, 1, 10)
    with pytest.raises(InvalidInputError, match="n_chunks"):
        writhe_vectors(_helix(t), SEGMENTS, 20)
    with pytest.raises(InvalidInputError, match="segments"):
        writhe_vectors(_helix(t), SEGMENTS[:, 0], 3)
    with pytest.raises(InvalidInputError, match="NaN"):
        writhe_vectors(np.full((10, 3), np.nan), SEGMENTS, 3)
