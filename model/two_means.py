"""k-means with two clusters, every restart at once: the fast path of Algorithm 1's clustering.

Segment discovery clusters the centres of curvature of every candidate part, (M + 1)(M + 2) / 2
parts of at most a few hundred points each. ``sklearn.cluster.KMeans(n_clusters=2, n_init=10)``
spends 3-5 ms per such call, nearly all of it in per-call and per-restart Python overhead, which
made it ~85 % of a model fit. :class:`TwoMeans` runs the same algorithm -- greedy k-means++
seeding (the best of 2 + floor(ln 2) = 2 sampled candidates for the second centre, as scikit-learn
does) followed by Lloyd iterations until the centres move by less than ``tol`` times the mean
variance of the data -- for all restarts in one set of array operations, and keeps the restart of
least inertia. The tests check that it reaches the same optimum as scikit-learn's KMeans.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array, as_positive_int, as_seed
from .errors import InvalidInputError

__all__ = ["TwoMeans"]


class TwoMeans:
    """Two-cluster k-means with ``n_init`` restarts evaluated together.

    Parameters
    ----------
    n_init : int, default 10
        Restarts; the one of least inertia is kept.
    max_iter : int, default 300
        Lloyd iterations per restart at most.
    tol : float, default 1e-4
        Convergence when every restart's centres move by less than ``tol`` times the mean
        per-coordinate variance of the data (scikit-learn's rule).
    random_state : int, numpy.random.Generator or None

    Attributes
    ----------
    cluster_centers_ : ndarray, shape (2, n_features)
    labels_ : ndarray of int, shape (n_samples,)
    inertia_ : float
        Sum of squared distances of the samples to their closest centre.
    """

    def __init__(self, n_init: int = 10, *, max_iter: int = 300, tol: float = 1e-4,
                 random_state: int | np.random.Generator | None = None):
        self.n_init = n_init
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state

    def fit(self, points: ArrayLike) -> TwoMeans:
        """Cluster ``points`` (n_samples >= 2, n_features) into two clusters."""
        x = as_finite_array(points, "points", ndim=2)
        n = len(x)
        if n < 2:
            raise InvalidInputError(f"two clusters need >= 2 points, got {n}")
        r = as_positive_int(self.n_init, "n_init")
        rng = np.random.default_rng(as_seed(self.random_state))
        x2 = np.einsum("ij,ij->i", x, x)
        first = x[rng.integers(n, size=r)]  # (r, d)
        d_first = np.maximum(x2[None] - 2.0 * first @ x.T + (first**2).sum(1)[:, None], 0.0)
        # Greedy k-means++: two candidates drawn with probability ~ D^2, keep the one that
        # lowers the potential most.
        total = d_first.sum(axis=1, keepdims=True)
        cum = np.cumsum(d_first, axis=1) / np.where(total > 0, total, 1.0)
        draws = rng.random((r, 2))
        cand = np.minimum((cum[:, None, :] < draws[..., None]).sum(axis=-1), n - 1)  # (r, 2)
        xc = x[cand]  # (r, 2, d)
        d_cand = np.maximum(x2[None, None] - 2.0 * xc @ x.T + (xc**2).sum(-1)[..., None], 0.0)
        potential = np.minimum(d_first[:, None], d_cand).sum(axis=-1)
        second = xc[np.arange(r), np.argmin(potential, axis=1)]
        centres = np.stack([first, second], axis=1)  # (r, 2, d)
        tol = float(self.tol) * float(np.mean(np.var(x, axis=0)))
        labels = self._assign(x, centres)
        for _ in range(as_positive_int(self.max_iter, "max_iter")):
            ones = labels.astype(float)  # (r, n): 1 in cluster 1
            counts = np.stack([n - ones.sum(axis=1), ones.sum(axis=1)], axis=1)  # (r, 2)
            sum1 = ones @ x
            sums = np.stack([x.sum(axis=0) - sum1, sum1], axis=1)  # (r, 2, d)
            new = np.where(counts[..., None] > 0, sums / np.maximum(counts, 1)[..., None], centres)
            shift = np.sum((new - centres) ** 2, axis=(1, 2))
            centres = new
            previous, labels = labels, self._assign(x, centres)
            # Converged: no label changed (strict), or the centres barely moved.
            if np.array_equal(labels, previous) or np.all(shift <= tol):
                break
        dist = x2[None, :, None] - 2.0 * self._products(x, centres) + (centres**2).sum(-1)[:, None]
        inertia = np.maximum(np.take_along_axis(dist, labels[..., None], axis=2)[..., 0], 0.0)
        inertia = inertia.sum(axis=1)
        best = int(np.argmin(inertia))
        self.cluster_centers_ = centres[best]
        self.labels_ = labels[best]
        self.inertia_ = float(inertia[best])
        return self

    @staticmethod
    def _products(x: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """x_i . c_rk for every restart r and centre k, shape (r, n, 2)."""
        r, k, d = centres.shape
        return (x @ centres.reshape(r * k, d).T).reshape(len(x), r, k).transpose(1, 0, 2)

    @classmethod
    def _assign(cls, x: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """Closest centre (0 or 1) of every point for every restart, shape (r, n)."""
        d = (centres**2).sum(-1)[:, None, :] - 2.0 * cls._products(x, centres)
        return (d[..., 1] < d[..., 0]).astype(np.intp)

    def fit_predict(self, points: ArrayLike) -> np.ndarray:
        """:meth:`fit`, then the labels."""
        return self.fit(points).labels_
