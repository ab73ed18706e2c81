"""Gauss linking integral (GLI) of segment pairs, linking number and writhe (Eqs. (8)-(10)).

The GLI of segments AB and CD is the signed solid angle Omega subtended by the parallelogram
{q - p : p in AB, q in CD} seen from the origin, divided by 4 pi (Klenin & Langowski 2000;
the paper's Eq. (10) is garbled, see docs/design.md). Omega is computed here as the sum of the two
spherical triangles (v1, v2, v3) and (v1, v3, v4) of the vectors v1 = C - A, v2 = D - A,
v3 = D - B, v4 = C - B, each by the Van Oosterom & Strackee (1983) formula
tan(Omega_k / 2) = -T / D_k, D = |a||b||c| + (a.b)|c| + (a.c)|b| + (b.c)|a| for the
triangle (a, b, c). Both triangles share the same triple product
T = v1 . (v2 x v3) = (C - A) . ((B - A) x (D - C)) (Omega has the sign of -T, the sign term of
Eq. (10)), and the two half-angles add into ONE ``arctan2``. This is algebraically the
Klenin-Langowski value (tests check it against their four-arcsine form, a numerical double
integral of Eq. (8), and ``topoly.gln``) with one transcendental call instead of four.

Two kernels share this formula: :func:`segment_gli` evaluates independent pairs
component-wise in cache-sized blocks; :func:`gli_matrix` (and the linking number and writhe
built on it) exploits that consecutive polyline edges share vertices and that most of the dot
products are bilinear, which turns them into small matrix products (see :func:`_chain_gli`).

Pairs whose four points are coplanar up to rounding (touching, collinear, parallel,
zero-length or exactly crossing segments) get exactly 0: the integrand of Eq. (8) vanishes for
coplanar pairs, and a crossing pair has no defined value (it jumps by 1/2 across the crossing).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array, as_points
from .errors import InvalidInputError

__all__ = ["segment_gli", "gli_matrix", "linking_number", "polyline_writhe"]

# A pair whose triple product is below this multiple of its rounding scale is coplanar.
_COPLANAR_TOL = 64.0 * np.finfo(np.float64).eps
# Pairs per block: the block's work arrays (~14 float64 each) stay in the L2 cache.
_BLOCK = 8192
_INV_2PI = 1.0 / (2.0 * np.pi)


def _dot(a, b, out, tmp):
    """Component-wise dot product of two 3-tuples of arrays, into ``out``."""
    np.multiply(a[0], b[0], out=out)
    np.multiply(a[1], b[1], out=tmp)
    np.add(out, tmp, out=out)
    np.multiply(a[2], b[2], out=tmp)
    np.add(out, tmp, out=out)
    return out


def _gli_from_vectors(v1, v2, v3, v4, out, buf):
    """GLI of a block of pairs from the corner vectors v1..v4 (each shape (3, k)), into ``out``.

    ``buf`` is (14, k) work space; nothing is allocated.
    """
    t, n1, n2, n3, n4, d12, d13, d34, T, d23, d14, c, D1, D2 = buf
    for v, nv in ((v1, n1), (v2, n2), (v3, n3), (v4, n4)):
        np.sqrt(_dot(v, v, nv, t), out=nv)
    _dot(v1, v2, d12, t)
    _dot(v4, v3, d34, t)
    _dot(v1, v3, d13, t)
    _dot(v2, v3, d23, t)
    _dot(v1, v4, d14, t)
    # Triple product T = v1 . (v2 x v3), the cross product written out per component.
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        np.multiply(v2[j], v3[k], out=c)
        np.multiply(v2[k], v3[j], out=t)
        np.subtract(c, t, out=c)
        if i == 0:
            np.multiply(c, v1[i], out=T)
        else:
            np.multiply(c, v1[i], out=c)
            np.add(T, c, out=T)
    # Van Oosterom-Strackee denominators of the triangles (v1, v2, v3) and (v1, v3, v4):
    # D1 = n1 n2 n3 + d12 n3 + d13 n2 + d23 n1, D2 = n1 n3 n4 + d13 n4 + d14 n3 + d34 n1.
    p13 = np.multiply(n1, n3, out=c)
    q = np.add(p13, d13, out=d13)
    np.multiply(q, n2, out=D1)
    np.multiply(d12, n3, out=t)
    np.add(D1, t, out=D1)
    np.multiply(d23, n1, out=t)
    np.add(D1, t, out=D1)
    np.multiply(q, n4, out=D2)
    np.multiply(d14, n3, out=t)
    np.add(D2, t, out=D2)
    np.multiply(d34, n1, out=t)
    np.add(D2, t, out=D2)
    # Rounding scale of T: n1 n3 (n2 + n4) bounds |v1||v2||v3| + |v1||v3||v4|.
    scale = np.add(n2, n4, out=d23)
    np.multiply(scale, p13, out=scale)
    # Omega / 2 = atan(T / D1) + atan(T / D2) = arg((D1 + iT)(D2 + iT)); |Omega| <= 2 pi.
    y = np.add(D1, D2, out=d14)
    np.multiply(y, T, out=y)
    x = np.multiply(D1, D2, out=D1)
    np.multiply(T, T, out=t)
    np.subtract(x, t, out=x)
    np.arctan2(y, x, out=out)
    # The minus sign orients the result like the double integral of Eq. (8).
    np.multiply(out, -_INV_2PI, out=out)
    np.abs(T, out=t)
    np.multiply(scale, _COPLANAR_TOL, out=scale)
    np.copyto(out, 0.0, where=np.less_equal(t, scale))
    return out


def segment_gli(a: ArrayLike, b: ArrayLike, c: ArrayLike, d: ArrayLike) -> np.ndarray:
    """Gauss linking integral Omega / (4 pi) of segments AB and CD, Eqs. (8)-(10) corrected.

    Parameters
    ----------
    a, b, c, d : array_like, shape (..., 3)
        End points (m) of the segments AB and CD; leading dimensions broadcast together.

    Returns
    -------
    numpy.ndarray, shape (...)
        GLI of each pair, in [-1/2, 1/2], oriented like the double integral of Eq. (8); its
        sign is that of ((D - C) x (B - A)) . (C - A), the sign term of Eq. (10). Coplanar
        pairs (touching, collinear, parallel, zero-length, crossing) give exactly 0.

    Raises
    ------
    InvalidInputError
        If an input is not (..., 3), holds NaN/inf, or the shapes do not broadcast.
    """
    pts = [
        as_finite_array(p, n, min_ndim=1, last=3)
        for p, n in zip((a, b, c, d), "abcd", strict=True)
    ]
    try:
        shape = np.broadcast_shapes(*(p.shape for p in pts))
    except ValueError as exc:
        raise InvalidInputError(
            f"a, b, c, d do not broadcast: shapes {[p.shape for p in pts]}"
        ) from exc
    lead = shape[:-1]
    n = int(np.prod(lead))
    # Components as contiguous rows (3, n): every kernel operation then streams memory.
    A, B, C, D = (np.ascontiguousarray(np.broadcast_to(p, shape).reshape(n, 3).T) for p in pts)
    out = np.empty(n)
    blk = min(_BLOCK, max(n, 1))
    buf = np.empty((14, blk))
    vec = np.empty((4, 3, blk))
    for s in range(0, n, blk):
        e = min(s + blk, n)
        v = vec[:, :, : e - s]
        np.subtract(C[:, s:e], A[:, s:e], out=v[0])
        np.subtract(D[:, s:e], A[:, s:e], out=v[1])
        np.subtract(D[:, s:e], B[:, s:e], out=v[2])
        np.subtract(C[:, s:e], B[:, s:e], out=v[3])
        _gli_from_vectors(v[0], v[1], v[2], v[3], out[s:e], buf[:, : e - s])
    return out.reshape(lead)


def _as_segments(segments, name: str) -> np.ndarray:
    seg = as_finite_array(segments, name, ndim=(2, 3))
    if seg.ndim == 2:  # a single segment (2, 3)
        seg = seg[None]
    if seg.shape[1:] != (2, 3):
        raise InvalidInputError(f"{name} must have shape (n_segments, 2, 3), got {seg.shape}")
    return seg


def gli_matrix(polyline: ArrayLike, segments: ArrayLike) -> np.ndarray:
    """GLI (Eqs. (8)-(10)) of every edge of a polyline against every segment of a set.

    Parameters
    ----------
    polyline : array_like, shape (n_points, 3)
        Vertices (m); edge i joins vertices i and i + 1.
    segments : array_like, shape (n_segments, 2, 3)
        Start and end point (m) of each segment; a single (2, 3) segment is accepted.

    Returns
    -------
    numpy.ndarray, shape (n_points - 1, n_segments)
        ``out[i, j] = segment_gli(p[i], p[i + 1], s[j, 0], s[j, 1])``. Summing rows gives the
        GLI of a whole chain (or a chunk of it) against each segment.
    """
    P = as_points(polyline, "polyline", min_points=2)
    seg = _as_segments(segments, "segments")
    return _chain_gli(P, seg[:, 0], seg[:, 1])


def _chain_gli(P: np.ndarray, C: np.ndarray, D: np.ndarray) -> np.ndarray:
    """GLI of the edges of polyline ``P`` (n + 1, 3) against segments C[j]D[j]: (n, m).

    The formula of :func:`_gli_from_vectors`, organised for a chain. With U_i = C - P_i,
    W_i = D - P_i and the edge e_i = P_(i+1) - P_i, pair (i, j) has the corners
    (U_i, W_i, W_(i+1), U_(i+1)): norms and U.W belong to (vertex, segment) nodes shared by
    neighbouring edges, and every dot product and the triple product is bilinear in a
    per-vertex (or per-edge) and a per-segment vector, i.e. a small matrix product (BLAS):

        |U_i|^2 = |P_i|^2 - 2 P_i.C + |C|^2,  U_i.W_i = |P_i|^2 - P_i.(C + D) + C.D,
        U_i.e_i = e_i.C - e_i.P_i,  W_i.e_i = e_i.D - e_i.P_i,
        T = (U_i x W_i).W_(i+1) = -e_i.(C x D) + (e_i x P_i).(D - C).

    Coordinates are centred first. Rounding: T is exact up to eps B with
    B = |e_i| (|C||D| + |D - C||P_i|), and pairs with |T| <= 64 eps B (coplanar up to rounding:
    touching, parallel, collinear, zero-length) get exactly 0; node norms below 1e-3 of the
    configuration's size, where the expanded |U|^2 would lose digits, are recomputed from
    coordinates.
    """
    origin = np.vstack([P, C, D]).mean(axis=0)
    P, C, D = P - origin, C - origin, D - origin
    n, m = len(P) - 1, len(C)
    A, E = P[:-1], np.diff(P, axis=0)
    p2 = np.einsum("ij,ij->i", P, P)
    Pn = np.c_[P, np.ones(n + 1), p2]  # (n + 1, 5) node rows
    RU = np.c_[-2 * C, np.einsum("ij,ij->i", C, C), np.ones(m)].T.copy()
    RW = np.c_[-2 * D, np.einsum("ij,ij->i", D, D), np.ones(m)].T.copy()
    RUW = np.c_[-(C + D), np.einsum("ij,ij->i", C, D), np.ones(m)].T.copy()
    EA = np.c_[E, -np.einsum("ij,ij->i", E, A)]  # (n, 4): U.e = EA @ [C, 1]
    Cone, Done = np.c_[C, np.ones(m)].T.copy(), np.c_[D, np.ones(m)].T.copy()
    ET = np.c_[-E, np.cross(E, A)]  # (n, 6): T = ET @ [C x D, D - C]
    GF = np.c_[np.cross(C, D), D - C].T.copy()
    ne = np.linalg.norm(E, axis=1)
    EB = np.c_[ne, ne * np.linalg.norm(A, axis=1)]
    GB = _COPLANAR_TOL * np.c_[np.linalg.norm(C, axis=1) * np.linalg.norm(D, axis=1),
                               np.linalg.norm(D - C, axis=1)].T
    close2 = 1e-6 * max(float(p2.max()), float(np.abs(RU[3]).max()), float(np.abs(RW[3]).max()))

    out = np.empty((n, m))
    rows = min(max(1, _BLOCK // max(m, 1)), n)
    node = np.empty((5, rows + 1, m))  # |U|^2, |W|^2, U.W, |U|, |W|
    pair = np.empty((8, rows, m))
    maskbuf = np.empty((rows, m), dtype=bool)
    for s in range(0, n, rows):
        e = min(s + rows, n)
        k = e - s
        nU2, nW2, dUW, nU, nW = node[:, : k + 1]
        t, M1, M2, T, B, a, b, c = pair[:, :k]
        np.matmul(Pn[s : e + 1], RU, out=nU2)
        np.matmul(Pn[s : e + 1], RW, out=nW2)
        np.matmul(Pn[s : e + 1], RUW, out=dUW)
        if min(nU2.min(), nW2.min()) < close2:
            _exact_nodes(P[s : e + 1], C, D, nU2, nW2, dUW, close2)
        np.sqrt(nU2, out=nU)
        np.sqrt(nW2, out=nW)
        np.matmul(EA[s:e], Cone, out=M1)
        np.matmul(EA[s:e], Done, out=M2)
        np.matmul(ET[s:e], GF, out=T)
        np.matmul(EB[s:e], GB, out=B)
        n1, n2, n3, n4 = nU[:-1], nW[:-1], nW[1:], nU[1:]
        d12, d34 = dUW[:-1], dUW[1:]
        d13 = np.subtract(d12, M1, out=a)
        d23 = np.subtract(nW2[:-1], M2, out=M2)
        d14 = np.subtract(nU2[:-1], M1, out=M1)
        # D1 = (n1 n3 + d13) n2 + d12 n3 + d23 n1, D2 = (n1 n3 + d13) n4 + d14 n3 + d34 n1.
        q = np.multiply(n1, n3, out=b)
        np.add(q, d13, out=q)
        D1 = np.multiply(q, n2, out=c)
        np.multiply(d12, n3, out=t)
        np.add(D1, t, out=D1)
        np.multiply(d23, n1, out=t)
        np.add(D1, t, out=D1)
        D2 = np.multiply(q, n4, out=q)
        np.multiply(d14, n3, out=t)
        np.add(D2, t, out=D2)
        np.multiply(d34, n1, out=t)
        np.add(D2, t, out=D2)
        y = np.add(D1, D2, out=a)
        np.multiply(y, T, out=y)
        x = np.multiply(D1, D2, out=D1)
        np.multiply(T, T, out=t)
        np.subtract(x, t, out=x)
        o = out[s:e]
        np.arctan2(y, x, out=o)
        np.multiply(o, -_INV_2PI, out=o)
        np.abs(T, out=t)
        np.copyto(o, 0.0, where=np.less_equal(t, B, out=maskbuf[:k]))
    return out


def _exact_nodes(P, C, D, nU2, nW2, dUW, close2):
    """Recompute |U|^2, |W|^2 and U.W from coordinates at nodes close to a segment end."""
    i, j = np.nonzero(np.minimum(nU2, nW2) < close2)
    U, W = C[j] - P[i], D[j] - P[i]
    nU2[i, j] = np.einsum("ij,ij->i", U, U)
    nW2[i, j] = np.einsum("ij,ij->i", W, W)
    dUW[i, j] = np.einsum("ij,ij->i", U, W)


def _closed(points: np.ndarray) -> np.ndarray:
    if np.array_equal(points[0], points[-1]):
        return points
    return np.vstack([points, points[:1]])


def linking_number(loop1: ArrayLike, loop2: ArrayLike) -> float:
    """Gauss linking number of two closed polygons, Eq. (8) summed over edge pairs (Eq. (10)).

    Parameters
    ----------
    loop1 : array_like, shape (n, 3)
    loop2 : array_like, shape (m, 3)
        Vertices (m) of each polygon; the closing edge from the last vertex back to the first
        is implied (a repeated first vertex is accepted).

    Returns
    -------
    float
        Sum of the GLI over all edge pairs: an integer up to rounding for disjoint loops.
    """
    L1 = _closed(as_points(loop1, "loop1", min_points=3))
    L2 = _closed(as_points(loop2, "loop2", min_points=3))
    return float(_chain_gli(L1, L2[:-1], L2[1:]).sum())


def polyline_writhe(polyline: ArrayLike, closed: bool = False) -> float:
    """Writhe of a polyline: Eq. (8) with both integrals along the same curve.

    Parameters
    ----------
    polyline : array_like, shape (n_points, 3)
        Vertices (m).
    closed : bool
        Add the closing edge from the last vertex back to the first.

    Returns
    -------
    float
        ``Wr = sum_{i != j} GLI(e_i, e_j)`` over ordered pairs of distinct edges (the double sum
        convention, i.e. twice the sum over unordered pairs). Adjacent edges share a vertex and
        are coplanar, so they contribute 0.
    """
    P = as_points(polyline, "polyline", min_points=2)
    if closed:
        P = _closed(P)
    if len(P) < 4:
        return 0.0
    # GLI is symmetric, so the full matrix is the double sum; its diagonal is 0 (collinear).
    return float(_chain_gli(P, P[:-1], P[1:]).sum())
