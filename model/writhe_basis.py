"""The writhe the model conditions on: leading directions of the chunk writhes (docs/design.md,
"Writhe width").

Algorithm 3 gives every demonstration a chunk writhe c in R^{n_chunks * n_segments} (GLI of each
chunk of the trajectory against each segment). With the paper's M_sub >= 2 N_W that is 8-48
numbers for 10-60 demonstrations, and a joint Gaussian over [c; s; omega] with
dim c + dim s >= N - 1 is fixed by its regularizer, not by the data: conditioning on c pins the
weights completely. The model therefore conditions on w = V^T (c - c_bar), the ``writhe_dim``
leading principal directions V of the chunk writhe *left unexplained by the context* (the
residual of its least-squares regression on s): directions that the context already predicts
add nothing to p(omega | s). By default writhe_dim = max(1, floor(N / 2) - d_s), so that
d_w + d_s <= N / 2 whenever the context leaves room for it, and no more directions than carry
99 % of that residual variance: the rest is rounding and sensor noise in the writhe, which no
trajectory reproduces (a step along a direction with < 1 % of the variance was realized at
10-30 %, against 90-105 % along the leading ones).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from sklearn.decomposition import PCA

from ._validation import as_finite_array, as_positive_int
from .errors import InvalidInputError
from .state import StateReader

__all__ = ["DEFAULT_SHARE", "WritheBasis", "default_writhe_dim"]


#: Share of the residual chunk-writhe variance the default writhe keeps.
DEFAULT_SHARE = 0.99


def default_writhe_dim(n_demos: int, n_context: int) -> int:
    """max(1, floor(N / 2) - d_s): the default writhe dimension's cap (module docstring)."""
    return max(1, n_demos // 2 - n_context)


class WritheBasis:
    """Linear map from chunk writhe c (d_c,) to the model's writhe w (d_w,), w = V^T (c - c_bar).

    Build it with :meth:`fit`.

    Attributes
    ----------
    mean : ndarray, shape (d_c,)
        c_bar, the demos' mean chunk writhe.
    components : ndarray, shape (d_w, d_c)
        Orthonormal rows V^T, the leading principal directions of the residual chunk writhe.
    explained : ndarray, shape (d_w,)
        Fraction of the residual chunk-writhe variance along each direction.
    """

    def __init__(self, mean: ArrayLike, components: ArrayLike, explained: ArrayLike):
        self.mean = as_finite_array(mean, "mean", ndim=1)
        self.components = as_finite_array(components, "components", ndim=2, last=len(self.mean))
        self.explained = as_finite_array(explained, "explained", ndim=1)
        if len(self.explained) != len(self.components):
            raise InvalidInputError("explained needs one entry per component")

    @property
    def dim(self) -> int:
        """d_w."""
        return len(self.components)

    @classmethod
    def fit(cls, chunk_writhe: ArrayLike, contexts: ArrayLike | None, writhe_dim: int,
            share: float | None = None) -> WritheBasis:
        """Leading directions of the chunk writhe given the context (module docstring).

        Parameters
        ----------
        chunk_writhe : array_like, shape (n_demos, d_c)
        contexts : array_like, shape (n_demos, d_s), or None
        writhe_dim : int
            d_w at most; also capped at d_c and at the number of demos minus one.
        share : float in (0, 1], optional
            Keep only the fewest leading directions carrying this share of the residual
            variance (the default rule uses :data:`DEFAULT_SHARE`); None: ``writhe_dim``.

        Returns
        -------
        WritheBasis
        """
        c = as_finite_array(chunk_writhe, "chunk_writhe", ndim=2)
        d = min(as_positive_int(writhe_dim, "writhe_dim"), c.shape[1], len(c) - 1)
        centred = c - c.mean(axis=0)
        if contexts is not None:
            s = as_finite_array(contexts, "contexts", ndim=2)
            sc = s - s.mean(axis=0)
            centred = centred - sc @ np.linalg.lstsq(sc, centred, rcond=None)[0]
        pca = PCA(n_components=max(d, 1), svd_solver="full").fit(centred)
        total = float(np.sum(np.var(centred, axis=0)))
        explained = pca.explained_variance_ratio_ if total > 0 else np.zeros(d)
        if share is not None and total > 0:
            keep = int(np.searchsorted(np.cumsum(explained), share * (1 - 1e-12))) + 1
            d = min(d, keep)
        return cls(c.mean(axis=0), pca.components_[:d], explained[:d])

    def transform(self, chunk_writhe: ArrayLike) -> np.ndarray:
        """w = V^T (c - c_bar) for c of shape (..., d_c); returns (..., d_w)."""
        c = as_finite_array(chunk_writhe, "chunk_writhe", last=len(self.mean))
        return (c - self.mean) @ self.components.T

    # ------------------------------------------------------------------ state
    def to_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """JSON-able meta and arrays (see :meth:`from_state`)."""
        return {}, {"mean": self.mean, "components": self.components, "explained": self.explained}

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray], what: str = "writhe basis"
                   ) -> WritheBasis:
        """Restore from :meth:`to_state`, every array checked (orthonormal rows)."""
        r = StateReader(meta, arrays, what)
        mean = r.array("mean", (None,))
        comps = r.array("components", (None, len(mean)))
        explained = r.array("explained", (len(comps),))
        if np.abs(comps @ comps.T - np.eye(len(comps))).max() > 1e-8:
            raise r.fail("array 'components' must have orthonormal rows")
        if np.any(explained < 0) or explained.sum() > 1 + 1e-9:
            raise r.fail("array 'explained' must hold fractions summing to <= 1")
        return cls(mean, comps, explained)
