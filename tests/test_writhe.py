"""Gauss linking integral, linking number and writhe (Eqs. (8)-(10)) against independent routes."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from scipy.spatial.transform import Rotation

from model.errors import InvalidInputError
from model.writhe import gli_matrix, linking_number, polyline_writhe, segment_gli


def gli_double_integral(a, b, c, d):
    """Eq. (8) over two segments, by adaptive quadrature (r1 on AB, r2 on CD)."""
    e, f = b - a, d - c
    ef = np.cross(e, f)

    def integrand(s, t):
        r = a + t * e - (c + s * f)
        return (r @ ef) / np.linalg.norm(r) ** 3

    val, _ = integrate.dblquad(integrand, 0, 1, 0, 1, epsabs=1e-11, epsrel=1e-11)
    return val / (4 * np.pi)


def gli_klenin_langowski(a, b, c, d):
    """The four-arcsine closed form of Klenin & Langowski (2000), as written in docs/design.md."""
    r13, r14, r23, r24, r12, r34 = c - a, d - a, c - b, d - b, b - a, d - c
    n = [np.cross(r13, r14), np.cross(r14, r24), np.cross(r24, r23), np.cross(r23, r13)]
    n = [v / np.linalg.norm(v) for v in n]
    omega = sum(np.arcsin(np.clip(n[i] @ n[(i + 1) % 4], -1, 1)) for i in range(4))
    return omega * np.sign(np.cross(r34, r12) @ r13) / (4 * np.pi)


def circle(n, radius=1.0, center=(0.0, 0.0, 0.0)):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[radius * np.cos(t), radius * np.sin(t), np.zeros(n)] + center


def test_matches_double_integral_of_eq8():
    rng = np.random.default_rng(1)
    for _ in range(8):
        a, b, c, d = rng.normal(size=(4, 3))
        assert segment_gli(a, b, c, d) == pytest.approx(gli_double_integral(a, b, c, d), abs=1e-6)


def test_matches_klenin_langowski_closed_form():
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(500, 4, 3))
    ours = segment_gli(pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3])
    ref = np.array([gli_klenin_langowski(*p) for p in pts])
    np.testing.assert_allclose(ours, ref, atol=1e-12)
    assert np.all(np.abs(ours) <= 0.5)


def test_matches_topoly_gln_on_open_chains():
    topoly = pytest.importorskip("topoly")
    rng = np.random.default_rng(3)
    for _ in range(3):
        P = np.cumsum(rng.normal(size=(12, 3)), axis=0)
        Q = np.cumsum(rng.normal(size=(10, 3)), axis=0) + rng.normal(size=3)
        M = gli_matrix(P, np.stack([Q[:-1], Q[1:]], axis=1))
        ref = topoly.gln(P.tolist(), Q.tolist(), precision_output=12)
        assert M.sum() == pytest.approx(ref, abs=1e-4)
        # Pair by pair: topoly rounds some tiny pairs to 0; every other pair agrees tightly.
        for i, j in [(0, 0), (3, 4), (7, 2), (10, 8)]:
            ref = topoly.gln(P[i:i + 2].tolist(), Q[j:j + 2].tolist(), precision_output=14)
            assert M[i, j] == pytest.approx(ref, abs=1e-9 if ref != 0 else 1e-4)


@pytest.mark.parametrize("n", [8, 50, 400])
def test_hopf_link_has_linking_number_one(n):
    loop1 = circle(n)
    loop2 = circle(n)[:, [0, 2, 1]] + [1.0, 0.0, 0.0]  # the xz-plane circle through the centre
    lk = linking_number(loop1, loop2)
    assert abs(lk) == pytest.approx(1.0, abs=1e-10)
    assert linking_number(loop1, loop2[::-1]) == pytest.approx(-lk, abs=1e-10)


def test_torus_link_has_integer_linking_number():
    # Two (2, 4) torus-link components wind twice around each other.
    t = np.linspace(0, 2 * np.pi, 600, endpoint=False)

    def torus_curve(phase):
        p, q = 1.0, 2.0
        r = 2 + np.cos(q * t + phase)
        return np.c_[r * np.cos(p * t), r * np.sin(p * t), -np.sin(q * t + phase)]

    assert abs(linking_number(torus_curve(0.0), torus_curve(np.pi))) == pytest.approx(2, abs=1e-8)
    assert linking_number(circle(50), circle(50, center=(5.0, 0, 0))) == pytest.approx(0, abs=1e-12)


def test_circle_against_its_axis():
    loop = np.vstack([circle(4000, radius=0.3), [[0.3, 0.0, 0.0]]])
    for h in (0.1, 0.5, 100.0):
        seg = np.array([[0.0, 0.0, -h], [0.0, 0.0, h]])
        total = gli_matrix(loop, seg).sum()
        # Closed form: the segment sees the disc under solid angles 2 pi (1 -+ h / sqrt(h^2 + r^2)).
        assert abs(total) == pytest.approx(h / np.hypot(h, 0.3), abs=1e-6)
    assert abs(total) == pytest.approx(1.0, abs=1e-5)


def test_sign_flips_on_reversal_and_symmetric_in_the_pair():
    rng = np.random.default_rng(4)
    a, b, c, d = rng.normal(size=(4, 100, 3))
    g = segment_gli(a, b, c, d)
    np.testing.assert_allclose(segment_gli(b, a, c, d), -g, atol=1e-14)
    np.testing.assert_allclose(segment_gli(a, b, d, c), -g, atol=1e-14)
    np.testing.assert_allclose(segment_gli(c, d, a, b), g, atol=1e-14)
    # A mirror image has the opposite handedness.
    np.testing.assert_allclose(segment_gli(-a, -b, -c, -d), -g, atol=1e-14)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scale=st.floats(1e-3, 1e3),
    shift=st.floats(-100, 100),
)
def test_invariant_under_rigid_motion_and_scaling(seed, scale, shift):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(4, 20, 3))
    R = Rotation.random(random_state=seed).as_matrix()
    moved = scale * pts @ R.T + shift * rng.normal(size=3)
    np.testing.assert_allclose(segment_gli(*moved), segment_gli(*pts), atol=1e-9)


def test_degenerate_pairs_give_exact_zero_without_warnings():
    x, y, z = np.eye(3)
    o = np.zeros(3)
    cases = [
        (o, x, x, x + y),  # touching end to start
        (o, x, o, y + z),  # sharing the start point
        (o, 2 * x, x, 3 * x),  # collinear, overlapping
        (o, x, 2 * x, 3 * x),  # collinear, disjoint
        (o, x, y, y + x),  # parallel
        (o, o, y, z),  # zero-length first segment
        (x, y, z, z),  # zero-length second segment
        (o, x, o, x),  # identical
        (o, x, x, o),  # identical, reversed
        (-x, x, -y, y),  # crossing at an interior point (coplanar)
        (o, x, 0.5 * x + y, 2 * x + y),  # coplanar, not touching
    ]
    a, b, c, d = (np.array(v) for v in zip(*cases, strict=True))
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        out = segment_gli(a, b, c, d)
    assert np.all(out == 0.0)


def test_broadcasting_of_leading_dims():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 5, 1, 3))
    c, d = rng.normal(size=(2, 1, 4, 3))
    out = segment_gli(a, b, c, d)
    assert out.shape == (5, 4)
    ref = [[segment_gli(a[i, 0], b[i, 0], c[0, j], d[0, j]) for j in range(4)] for i in range(5)]
    np.testing.assert_allclose(out, ref, atol=1e-15)
    assert segment_gli(a[0, 0], b[0, 0], c[0, 0], d[0, 0]).shape == ()


def test_gli_matrix_matches_pairwise_values():
    rng = np.random.default_rng(6)
    P = np.cumsum(rng.normal(size=(40, 3)), axis=0)
    S = rng.normal(size=(7, 2, 3)) * 3
    M = gli_matrix(P, S)
    assert M.shape == (39, 7)
    ref = segment_gli(P[:-1, None], P[1:, None], S[None, :, 0], S[None, :, 1])
    np.testing.assert_allclose(M, ref, atol=1e-14)
    np.testing.assert_allclose(gli_matrix(P, S[0])[:, 0], M[:, 0], atol=1e-15)
    # A segment starting exactly on a polyline vertex touches two edges: exact zeros there.
    touching = gli_matrix(P, np.array([[P[5], P[5] + [0.0, 0.0, 1.0]]]))[:, 0]
    assert touching[4] == 0.0 and touching[5] == 0.0


def test_polyline_writhe_is_the_double_sum():
    rng = np.random.default_rng(7)
    P = np.cumsum(rng.normal(size=(25, 3)), axis=0)
    e0, e1 = P[:-1], P[1:]
    pair = segment_gli(e0[:, None], e1[:, None], e0[None], e1[None])
    i, j = np.triu_indices(len(e0), k=2)
    assert polyline_writhe(P) == pytest.approx(2 * pair[i, j].sum(), abs=1e-12)
    assert polyline_writhe(P * [1, 1, -1]) == pytest.approx(-polyline_writhe(P), abs=1e-12)
    assert polyline_writhe(circle(30), closed=True) == pytest.approx(0.0, abs=1e-14)
    assert polyline_writhe(P[:3]) == 0.0


def test_trefoil_obeys_calugareanu_white_lk_equals_wr_plus_tw():
    # Independent route to the writhe: Wr = Lk(K, K + eps N) - Tw, with the Frenet ribbon's
    # twist Tw = (1 / 2 pi) \int tau ds from the curve's analytic derivatives.
    t = np.linspace(0, 2 * np.pi, 600, endpoint=False)
    s1, c1, s2, c2, s3, c3 = (f(k * t) for k in (1, 2, 3) for f in (np.sin, np.cos))
    K = np.c_[s1 + 2 * s2, c1 - 2 * c2, -s3]
    d1 = np.c_[c1 + 4 * c2, -s1 + 4 * s2, -3 * c3]
    d2 = np.c_[-s1 - 8 * s2, -c1 + 8 * c2, 9 * s3]
    d3 = np.c_[-c1 - 16 * c2, s1 - 16 * s2, 27 * c3]
    b = np.cross(d1, d2)
    torsion = np.einsum("ij,ij->i", b, d3) / np.einsum("ij,ij->i", b, b)
    twist = np.mean(torsion * np.linalg.norm(d1, axis=1))  # periodic trapezoid rule
    normal = np.cross(b, d1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    lk = linking_number(K, K + 0.01 * normal)
    assert lk == pytest.approx(round(lk), abs=1e-9)
    assert polyline_writhe(K, closed=True) == pytest.approx(lk - twist, abs=1e-5)


@pytest.mark.parametrize(
    "args",
    [
        (np.zeros(3), np.ones(3), np.zeros(3), np.array([1.0, np.nan, 0.0])),
        (np.zeros(2), np.ones(2), np.zeros(2), np.ones(2)),
        (np.zeros((4, 3)), np.ones((5, 3)), np.zeros(3), np.ones(3)),
        (np.zeros(3), np.ones(3), np.zeros(3), "abc"),
    ],
)
def test_segment_gli_rejects_bad_input(args):
    with pytest.raises(InvalidInputError):
        segment_gli(*args)


def test_chain_functions_reject_bad_input():
    P = np.cumsum(np.ones((5, 3)), axis=0)
    with pytest.raises(InvalidInputError, match="segments"):
        gli_matrix(P, np.ones((3, 3, 3)))
    with pytest.raises(InvalidInputError, match="NaN"):
        gli_matrix(np.where(P > 4, np.inf, P), np.ones((1, 2, 3)))
    with pytest.raises(InvalidInputError, match="at least 2"):
        gli_matrix(P[:1], np.ones((1, 2, 3)))
    with pytest.raises(InvalidInputError, match="loop2"):
        linking_number(circle(10), circle(10)[:2])
    with pytest.raises(InvalidInputError):
        polyline_writhe(np.ones((4, 4)))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(1e-3, 1e3), shift=st.floats(-1e3, 1e3))
def test_chain_route_agrees_with_pairwise_route_anywhere(seed, scale, shift):
    rng = np.random.default_rng(seed)
    P = scale * (np.cumsum(rng.normal(size=(30, 3)), axis=0) + shift)
    S = scale * (rng.normal(size=(6, 2, 3)) * 3 + shift)
    M = gli_matrix(P, S)
    ref = segment_gli(P[:-1, None], P[1:, None], S[None, :, 0], S[None, :, 1])
    np.testing.assert_allclose(M, ref, atol=1e-9)


def test_chain_route_near_a_segment_end_and_through_a_segment():
    # A polyline passing 1e-7 from a segment's end point and just past its middle.
    t = np.linspace(-1, 1, 201)
    P = np.c_[t, np.full_like(t, 1e-7), 0.3 * t**2]
    S = np.array([[[0.0, 0.0, -1.0], [0.0, 0.0, 0.0]], [[0.5, -1.0, 0.0], [0.5, 1.0, 0.0]]])
    M = gli_matrix(P + 50.0, S + 50.0)
    ref = segment_gli(P[:-1, None], P[1:, None], S[None, :, 0], S[None, :, 1])
    np.testing.assert_allclose(M, ref, atol=1e-9)
    assert np.abs(M).max() > 0.1  # the close pairs carry a large share of the GLI


def test_sign_is_the_sign_term_of_eq10():
    rng = np.random.default_rng(8)
    a, b, c, d = rng.normal(size=(4, 200, 3))
    sign_term = np.sign(np.einsum("ij,ij->i", np.cross(d - c, b - a), c - a))
    np.testing.assert_array_equal(np.sign(segment_gli(a, b, c, d)), sign_term)
