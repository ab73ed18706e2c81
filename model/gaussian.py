"""A multivariate Gaussian with named blocks: marginals, conditionals (Eq. (12)), sampling, and
the decontextualization of ProMP weights (Eqs. (13)-(16)).

Regularizer: conditioning on a block g factorizes Sigma_gg + r I by Cholesky, with
r = ``regularization`` * mean(diag Sigma_gg) (relative, so it is unit-free). A covariance fitted
from N samples has rank <= N - 1, and the jitter keeps such blocks factorizable; a block that is
still not positive definite raises :class:`~model.errors.SingularCovarianceError`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import linalg

from ._validation import as_finite_array, as_nonnegative_float, as_positive_int, check_rng
from .errors import InsufficientDataError, InvalidInputError, SingularCovarianceError

__all__ = ["Gaussian", "context_gain", "decontextualize"]

Block = str | slice | Sequence[int] | Sequence[str] | np.ndarray


def _cho(cov: np.ndarray, regularization: float, what: str):
    """Cholesky factor of ``cov`` + relative jitter, or SingularCovarianceError."""
    k = len(cov)
    scale = float(np.trace(cov)) / k if k else 0.0
    jitter = regularization * scale if scale > 0 else regularization
    try:
        return linalg.cho_factor(cov + jitter * np.eye(k), lower=True, check_finite=False)
    except linalg.LinAlgError as exc:
        raise SingularCovarianceError(
            f"covariance of {what} is not positive definite even with a relative "
            f"regularization of {regularization:g}; raise the regularization or drop "
            f"redundant dimensions"
        ) from exc


class Gaussian:
    """Multivariate normal N(mean, cov) whose dimensions can be grouped into named blocks.

    Parameters
    ----------
    mean : array_like, shape (dim,)
    cov : array_like, shape (dim, dim)
        Symmetric positive semi-definite covariance (symmetrized on input).
    blocks : dict of str to slice or sequence of int, optional
        Names for groups of dimensions, e.g. ``{"w": slice(0, 8), "s": [8, 9]}``.
    regularization : float
        Relative diagonal jitter used when a block is factorized (see the module docstring).
    """

    def __init__(
        self,
        mean: ArrayLike,
        cov: ArrayLike,
        blocks: Mapping[str, slice | Sequence[int]] | None = None,
        regularization: float = 1e-9,
    ):
        self.mean = as_finite_array(mean, "mean", ndim=1)
        d = len(self.mean)
        cov = as_finite_array(cov, "cov", ndim=2)
        if cov.shape != (d, d):
            raise InvalidInputError(f"cov must be ({d}, {d}) to match mean, got {cov.shape}")
        tol = 1e-8 * max(float(np.abs(cov).max(initial=0.0)), 1e-300)
        if np.abs(cov - cov.T).max(initial=0.0) > tol:
            raise InvalidInputError("cov must be symmetric")
        self.cov = 0.5 * (cov + cov.T)
        self.regularization = as_nonnegative_float(regularization, "regularization")
        self.blocks: dict[str, np.ndarray] = {}
        for name, spec in (blocks or {}).items():
            if not isinstance(name, str):
                raise InvalidInputError(f"block names must be strings, got {name!r}")
            self.blocks[name] = self._indices(spec)
        self._factor = None

    @property
    def dim(self) -> int:
        """Number of dimensions."""
        return len(self.mean)

    def _indices(self, block: Block) -> np.ndarray:
        """Index array of a block given by name, slice, index array, or list of names."""
        d = self.dim
        if isinstance(block, str):
            if block not in self.blocks:
                raise InvalidInputError(f"unknown block {block!r}; known: {sorted(self.blocks)}")
            return self.blocks[block]
        if isinstance(block, slice):
            return np.arange(d)[block]
        if isinstance(block, Sequence) and block and all(isinstance(b, str) for b in block):
            return np.concatenate([self._indices(b) for b in block])
        idx = np.asarray(block)
        if idx.ndim != 1 or not (idx.size == 0 or np.issubdtype(idx.dtype, np.integer)):
            raise InvalidInputError(
                f"a block must be a name, slice or 1-D int array, got {block!r}"
            )
        if idx.size and (idx.min() < -d or idx.max() >= d):
            raise InvalidInputError(f"block indices {idx} out of range for dimension {d}")
        idx = idx % d if idx.size else idx.astype(int)
        if len(np.unique(idx)) != len(idx):
            raise InvalidInputError(f"block indices {idx} repeat an index")
        return idx

    def _sub_blocks(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        """Blocks wholly inside ``idx``, re-indexed into the order of ``idx``."""
        pos = {int(j): k for k, j in enumerate(idx)}
        return {
            name: np.array([pos[int(j)] for j in b], dtype=int)
            for name, b in self.blocks.items()
            if b.size and all(int(j) in pos for j in b)
        }

    def marginal(self, block: Block) -> Gaussian:
        """Marginal distribution of a block (name, slice, index array or list of names)."""
        idx = self._indices(block)
        return Gaussian(
            self.mean[idx], self.cov[np.ix_(idx, idx)], self._sub_blocks(idx), self.regularization
        )

    def condition(self, given: Mapping, regularization: float | None = None) -> Gaussian:
        """Conditional distribution of the remaining dimensions given values of blocks, Eq. (12).

        mu_r|g = mu_r + Sigma_rg Sigma_gg^-1 (x_g - mu_g),
        Sigma_r|g = Sigma_rr - Sigma_rg Sigma_gg^-1 Sigma_gr, with Cholesky solves.

        Parameters
        ----------
        given : dict
            ``{block: value}``, each value of the block's size; a block key is a name, a
            tuple of indices, or a tuple of names (slices are not hashable before 3.12).
        regularization : float, optional
            Overrides ``self.regularization`` for this call.

        Returns
        -------
        Gaussian
            Over the dimensions not in ``given`` (ascending order), block names kept.
        """
        if not isinstance(given, Mapping) or not given:
            raise InvalidInputError("given must be a non-empty dict {block: value}")
        reg = self.regularization if regularization is None else regularization
        reg = as_nonnegative_float(reg, "regularization")
        idx_parts, vals = [], []
        for block, value in given.items():
            idx = self._indices(block)
            val = as_finite_array(value, f"value of block {block!r}").reshape(-1)
            if val.size != idx.size:
                raise InvalidInputError(
                    f"value of block {block!r} has {val.size} entries, the block has {idx.size}"
                )
            idx_parts.append(idx)
            vals.append(val)
        g = np.concatenate(idx_parts)
        if len(np.unique(g)) != len(g):
            raise InvalidInputError("the given blocks overlap")
        r = np.setdiff1d(np.arange(self.dim), g)
        if r.size == 0:
            raise InvalidInputError("nothing left to condition: given covers every dimension")
        factor = _cho(self.cov[np.ix_(g, g)], reg, f"the given blocks {list(given)}")
        S_rg = self.cov[np.ix_(r, g)]
        gain = linalg.cho_solve(factor, S_rg.T, check_finite=False).T
        mean = self.mean[r] + gain @ (np.concatenate(vals) - self.mean[g])
        cov = self.cov[np.ix_(r, r)] - gain @ S_rg.T
        return Gaussian(mean, cov, self._sub_blocks(r), self.regularization)

    def _sampling_factor(self) -> np.ndarray:
        """A matrix L with L L^T = cov (Cholesky; eigen-factor if cov is only semi-definite)."""
        if self._factor is None:
            try:
                L = np.linalg.cholesky(self.cov)
                # A singular PSD matrix may still "factor" with rounding-level pivots, which
                # would add noise outside its range: use the eigen-factor for those.
                if np.min(np.diag(L)) ** 2 <= 1e-10 * np.max(np.diag(self.cov)):
                    raise np.linalg.LinAlgError
                self._factor = L
            except np.linalg.LinAlgError:
                vals, vecs = np.linalg.eigh(self.cov)
                if vals.min() < -1e-8 * max(vals.max(), 0.0):
                    raise SingularCovarianceError("cov has negative eigenvalues") from None
                # Rounding-level eigenvalues are zeros of the true matrix.
                vals[vals <= 1e-12 * max(vals.max(), 0.0)] = 0.0
                self._factor = vecs * np.sqrt(vals)
        return self._factor

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` samples, shape (n, dim), with the given numpy Generator."""
        n = as_positive_int(n, "n")
        z = check_rng(rng).standard_normal((n, self.dim))
        return self.mean + z @ self._sampling_factor().T

    def log_pdf(self, x: ArrayLike) -> np.ndarray | float:
        """Log density at ``x`` of shape (dim,) (returns float) or (n, dim) (returns (n,))."""
        x = as_finite_array(x, "x", ndim=(1, 2), last=self.dim)
        c, low = _cho(self.cov, self.regularization, "the distribution")
        diff = np.atleast_2d(x) - self.mean
        z = linalg.solve_triangular(c, diff.T, lower=low, check_finite=False)
        logdet = 2.0 * np.log(np.diag(c)).sum()
        out = -0.5 * (np.einsum("ij,ij->j", z, z) + logdet + self.dim * np.log(2 * np.pi))
        return float(out[0]) if x.ndim == 1 else out

    @classmethod
    def fit(
        cls,
        X: ArrayLike,
        blocks: Mapping[str, slice | Sequence[int]] | None = None,
        regularization: float = 1e-9,
    ) -> Gaussian:
        """Maximum-likelihood Gaussian (mean, covariance with 1/n) from samples (n, dim)."""
        X = as_finite_array(X, "X", ndim=2)
        if len(X) < 2:
            raise InsufficientDataError(f"fitting a Gaussian needs >= 2 samples, got {len(X)}")
        return cls(X.mean(axis=0), np.cov(X, rowvar=False, bias=True), blocks, regularization)


def context_gain(
    weights: ArrayLike, contexts: ArrayLike, regularization: float = 1e-9
) -> tuple[np.ndarray, np.ndarray]:
    """Sigma_ws Sigma_s^-1 and mu_s of the ML joint Gaussian of [omega; s] (Eqs. (13)-(14)).

    Parameters
    ----------
    weights : array_like, shape (n, d_w)
    contexts : array_like, shape (n, d_s) or (n,)
    regularization : float
        Relative diagonal jitter on Sigma_s.

    Returns
    -------
    gain : numpy.ndarray, shape (d_w, d_s)
        omega_k = nu_k + gain (s_k - mu_s) (Eq. (14)).
    mu_s : numpy.ndarray, shape (d_s,)

    Raises
    ------
    SingularCovarianceError
        If context columns are constant or collinear (named in the message).
    """
    W = as_finite_array(weights, "weights", ndim=2)
    S = as_finite_array(contexts, "contexts", ndim=(1, 2))
    S = S[:, None] if S.ndim == 1 else S
    if len(S) != len(W):
        raise InvalidInputError(f"weights has {len(W)} rows but contexts has {len(S)}")
    n, d_s = S.shape
    if n < 2:
        raise InsufficientDataError(f"decontextualization needs >= 2 samples, got {n}")
    Sc = S - S.mean(axis=0)
    sd = np.sqrt((Sc**2).mean(axis=0))
    scale = np.maximum(np.abs(S).max(axis=0), 1e-300)
    const = np.flatnonzero(sd <= 1e-12 * scale)
    if const.size:
        raise SingularCovarianceError(
            f"context column(s) {const.tolist()} are constant; drop them before decontextualizing"
        )
    # Collinearity shows as a near-zero eigenvalue of the correlation matrix.
    corr = (Sc / sd).T @ (Sc / sd) / n
    vals, vecs = np.linalg.eigh(corr)
    if vals[0] <= 1e-10 * d_s:
        cols = np.flatnonzero(np.abs(vecs[:, 0]) > 1e-3).tolist()
        why = f" (only {n} samples for {d_s} columns)" if n <= d_s else ""
        raise SingularCovarianceError(
            f"context columns {cols} are collinear{why}; drop or combine them"
        )
    Wc = W - W.mean(axis=0)
    factor = _cho(Sc.T @ Sc / n, as_nonnegative_float(regularization, "regularization"), "s")
    return linalg.cho_solve(factor, Sc.T @ Wc / n, check_finite=False).T, S.mean(axis=0)


def decontextualize(
    weights: ArrayLike, contexts: ArrayLike, regularization: float = 1e-9
) -> np.ndarray:
    """Remove the linear dependence of ProMP weights on the context, Eqs. (13)-(16).

    nu_k = omega_k - Sigma_ws Sigma_s^-1 (s_k - mu_s) (Eq. (15)), with the ML joint Gaussian of
    [omega; s] (Eq. (13)) and a Cholesky solve (:func:`context_gain`). The mean of nu equals the
    mean of omega.

    Parameters
    ----------
    weights : array_like, shape (n, d_w)
    contexts : array_like, shape (n, d_s) or (n,)
    regularization : float
        Relative diagonal jitter on Sigma_s.

    Returns
    -------
    numpy.ndarray, shape (n, d_w)
        Decontextualized weights nu.

    Raises
    ------
    SingularCovarianceError
        If context columns are constant or collinear (named in the message).
    """
    gain, mu_s = context_gain(weights, contexts, regularization)
    S = as_finite_array(contexts, "contexts", ndim=(1, 2))
    S = S[:, None] if S.ndim == 1 else S
    return as_finite_array(weights, "weights", ndim=2) - (S - mu_s) @ gain.T
