"""The joint Gaussian over [w; s; omega] of Eq. (22), its conditionals (Eq. (12)) and sampling.

w (writhe, :mod:`model.writhe_basis`) and s (context) are z-scored per column before the fit (a
column with no spread keeps scale 1), so one relative regularizer suits both whatever their
units. The covariance is the maximum-likelihood one plus diag(lambda_ws I, lambda_omega I):
lambda_ws = ``regularization`` (a fraction of each standardized column's unit variance),
lambda_omega = ``cov_regularization`` (m^2, the ProMP's), added within the weights that satisfy
the rest constraints (:mod:`model.rest`; the demos' weights do), so every mode below keeps them.
Conditioning on [w; s] equals a ridge regression of omega on the standardized [w; s] with penalty
n_demos * lambda_ws.

Every conditional covariance is shared by all values of what is given and every conditional mean
is affine in it, so :meth:`WritheJoint.sample` factorizes each gain once (cached) and draws a
whole batch, one context per row, in matrix products. The modes (docs/design.md, "Sampling
modes"; :data:`MODES`):

- ``baseline``: omega ~ p(omega | s);
- ``mean``: omega = E[omega | s], no writhe, no weight noise;
- ``shrunk``: omega ~ N(E[omega | s], beta Sigma_{omega|s}), no writhe;
- ``writhe``: w ~ p(w | s), then omega ~ p(omega | w, s): the same law of omega as ``baseline``;
- ``writhe-mean``: w = E[w | s], then omega ~ p(omega | w, s);
- ``tempered``: w ~ N(E[w | s], beta Sigma_{w|s}), then omega ~ p(omega | w, s);
- ``conditioned``: w given, then omega ~ p(omega | w, s).

Without a context (a context-free model, or ``contexts=None``) s is marginalized out.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy import linalg

from ._validation import as_finite_array, check_rng
from .errors import InvalidInputError, SingularCovarianceError
from .gaussian import Gaussian
from .state import StateReader

__all__ = ["MODES", "WritheJoint"]

#: Sampling modes, in the order tables report them.
MODES = ("baseline", "mean", "shrunk", "writhe", "writhe-mean", "tempered", "conditioned")
_WRITHE_SCALE = {"writhe": 1.0, "writhe-mean": 0.0}


def _scales(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean, sd = x.mean(axis=0), x.std(axis=0)
    return mean, np.where(sd > 1e-12 * max(float(sd.max(initial=0.0)), 1e-300), sd, 1.0)


class WritheJoint:
    """Gaussian of Eq. (22) with blocks ``w``, ``s`` (if any) and ``omega``.

    Build it with :meth:`fit`. Writhe and context go in and come out in their own units.

    Attributes
    ----------
    gaussian : Gaussian
        Over [standardized w; standardized s; omega].
    w_mean, w_scale : ndarray, shape (d_w,)
    s_mean, s_scale : ndarray, shape (d_s,) or None
    """

    def __init__(self, gaussian: Gaussian, w_mean, w_scale, s_mean=None, s_scale=None):
        self.gaussian = gaussian
        self.w_mean, self.w_scale = np.asarray(w_mean, float), np.asarray(w_scale, float)
        self.s_mean = None if s_mean is None else np.asarray(s_mean, float)
        self.s_scale = None if s_scale is None else np.asarray(s_scale, float)
        self._cache: dict = {}

    @property
    def d_w(self) -> int:
        """Writhe dimension."""
        return len(self.w_mean)

    @property
    def d_s(self) -> int:
        """Context dimension (0 without context)."""
        return 0 if self.s_mean is None else len(self.s_mean)

    @classmethod
    def fit(cls, writhe, contexts, weights, regularization: float = 1e-6,
            cov_regularization: float = 1e-6, weight_projector: ArrayLike | None = None
            ) -> WritheJoint:
        """Fit Eq. (22) to the demos' writhe (n, d_w), contexts (n, d_s) or None, weights (n, n_w).

        ``weight_projector`` (n_w, n_w): projector onto the allowed weights
        (:meth:`model.promp.ProMP.weight_projector`); the omega jitter is
        ``cov_regularization`` times it (default: the identity).
        """
        w = as_finite_array(writhe, "writhe", ndim=2)
        om = as_finite_array(weights, "weights", ndim=2)
        if len(w) != len(om) or (contexts is not None and len(contexts) != len(om)):
            raise InvalidInputError("writhe, contexts and weights need one row per demo")
        w_mean, w_scale = _scales(w)
        parts, s_mean, s_scale = [(w - w_mean) / w_scale], None, None
        if contexts is not None:
            s = as_finite_array(contexts, "contexts", ndim=2)
            s_mean, s_scale = _scales(s)
            parts.append((s - s_mean) / s_scale)
        d_a = sum(p.shape[1] for p in parts)
        x = np.hstack([*parts, om])
        n_w = om.shape[1]
        P = np.eye(n_w) if weight_projector is None else as_finite_array(
            weight_projector, "weight_projector", ndim=2, last=n_w)
        cov = np.cov(x, rowvar=False, bias=True)
        cov[:d_a, :d_a] += regularization * np.eye(d_a)
        cov[d_a:, d_a:] += cov_regularization * P
        mean = x.mean(axis=0)
        blocks = {"w": slice(0, w.shape[1]), "omega": slice(d_a, None)}
        if contexts is not None:
            blocks["s"] = slice(w.shape[1], d_a)
        return cls(Gaussian(mean, cov, blocks, 0.0), w_mean, w_scale, s_mean, s_scale)

    # ------------------------------------------------------------- conversion
    def _w(self, writhe) -> np.ndarray:
        w = np.atleast_2d(as_finite_array(writhe, "writhe", ndim=(1, 2), last=self.d_w))
        return (w - self.w_mean) / self.w_scale

    def _s(self, context) -> np.ndarray | None:
        """One context (d_s,) standardized, or None."""
        if context is None:
            return None
        if self.s_mean is None:
            raise InvalidInputError("the model was fitted without contexts; pass context=None")
        c = as_finite_array(context, "context", ndim=(0, 1)).reshape(-1)
        if c.size != self.d_s:
            raise InvalidInputError(f"context has {c.size} entries, expected {self.d_s}")
        return (c - self.s_mean) / self.s_scale

    def _s_rows(self, contexts, n: int) -> np.ndarray | None:
        """Contexts (d_s,) or (n, d_s) as n standardized rows, or None."""
        if contexts is None:
            return None
        if np.ndim(contexts) < 2:
            return np.tile(self._s(contexts), (n, 1))
        if self.s_mean is None:
            raise InvalidInputError("the model was fitted without contexts; pass context=None")
        c = as_finite_array(contexts, "contexts", ndim=2, last=self.d_s)
        if len(c) != n:
            raise InvalidInputError(f"per-sample contexts need {n} rows, got {len(c)}")
        return (c - self.s_mean) / self.s_scale

    def _given_context(self, context) -> Gaussian:
        s = self._s(context)
        return self.gaussian if s is None else self.gaussian.condition({"s": s})

    # --------------------------------------------------------- conditionals
    def _affine(self, given: tuple[str, ...], target: str):
        """p(target | given) as (given indices, gain K, zero-mean noise Gaussian), cached."""
        key = (given, target)
        if key not in self._cache:
            g = self.gaussian
            gi = (np.concatenate([g.blocks[b] for b in given]) if given
                  else np.zeros(0, dtype=int))
            ti = g.blocks[target]
            cov = g.cov[np.ix_(ti, ti)]
            gain = np.zeros((len(ti), 0))
            if gi.size:
                cross = g.cov[np.ix_(gi, ti)]
                try:
                    factor = linalg.cho_factor(g.cov[np.ix_(gi, gi)], lower=True)
                except linalg.LinAlgError as exc:
                    raise SingularCovarianceError(
                        f"the covariance of {' and '.join(given)} is not positive definite; "
                        f"raise regularization"
                    ) from exc
                gain = linalg.cho_solve(factor, cross).T
                cov = cov - gain @ cross
            noise = Gaussian(np.zeros(len(ti)), 0.5 * (cov + cov.T), regularization=0.0)
            self._cache[key] = (gi, gain, noise)
        return self._cache[key]

    def _mean(self, given: tuple[str, ...], target: str, values: np.ndarray | None, n: int):
        """E[target | given = values] for n rows (values (n, dim given) or None)."""
        gi, gain, _ = self._affine(given, target)
        mu = self.gaussian.mean[self.gaussian.blocks[target]]
        if not gi.size:
            return np.tile(mu, (n, 1))
        return mu + (values - self.gaussian.mean[gi]) @ gain.T

    def writhe_distribution(self, context=None) -> Gaussian:
        """p(w | s), or p(w) without context, in writhe units (Eq. (12))."""
        m = self._given_context(context).marginal("w")
        return Gaussian(self.w_mean + self.w_scale * m.mean,
                        m.cov * np.outer(self.w_scale, self.w_scale), regularization=0.0)

    def weights_distribution(self, context=None, writhe=None) -> Gaussian:
        """p(omega | s, w) for one context and/or one writhe vector (Eq. (12))."""
        s = self._s(context)
        given = {} if s is None else {"s": s}
        if writhe is not None:
            w = self._w(writhe)
            if len(w) != 1:
                raise InvalidInputError("weights_distribution takes one writhe vector (d_w,)")
            given["w"] = w[0]
        return (self.gaussian.condition(given) if given else self.gaussian).marginal("omega")

    def writhe_explained(self, design: ArrayLike) -> float:
        """1 - tr(Psi Sigma_{omega|w,s} Psi^T) / tr(Psi Sigma_{omega|s} Psi^T).

        The fraction of the variance of the positions Psi omega (given the context) that the
        writhe explains; ``design`` Psi is the ProMP's (n_steps * n_dofs, n_w) design matrix.
        """
        psi = as_finite_array(design, "design", ndim=2)
        s = ("s",) if self.d_s else ()
        before = self._affine(s, "omega")[2].cov
        after = self._affine(("w", *s), "omega")[2].cov
        total = float(np.sum((psi @ before) * psi))
        return 1.0 - float(np.sum((psi @ after) * psi)) / total if total > 0 else 0.0

    # ------------------------------------------------------------- sampling
    def sample(self, n: int, contexts, mode: str, beta: float = 1.0, writhe=None, *,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None]:
        """n draws in one of :data:`MODES` (module docstring), one context per row.

        Parameters
        ----------
        n : int
        contexts : None, array_like (d_s,) or (n, d_s)
            None marginalizes over s.
        mode : str
        beta : float
            Scale of ``shrunk`` and ``tempered``.
        writhe : None or array_like (n, d_w)
            Only with ``conditioned`` (writhe units).
        rng : numpy.random.Generator

        Returns
        -------
        omega : ndarray, shape (n, n_w)
        writhe : ndarray, shape (n, d_w), or None in the no-writhe modes
        """
        rng = check_rng(rng)
        s = self._s_rows(contexts, n)
        given_s = () if s is None else ("s",)
        if mode in ("baseline", "mean", "shrunk"):
            omega = self._mean(given_s, "omega", s, n)
            if mode != "mean":
                scale = 1.0 if mode == "baseline" else beta
                omega = omega + np.sqrt(scale) * self._affine(given_s, "omega")[2].sample(n, rng)
            return omega, None
        if mode == "conditioned":
            w = self._w(writhe)
            if len(w) != n:
                raise InvalidInputError(f"writhe needs {n} rows, got {len(w)}")
        elif mode in _WRITHE_SCALE or mode == "tempered":
            w = self._mean(given_s, "w", s, n)
            scale = _WRITHE_SCALE.get(mode, beta)
            if scale > 0:
                w = w + np.sqrt(scale) * self._affine(given_s, "w")[2].sample(n, rng)
        else:
            raise InvalidInputError(f"unknown mode {mode!r}; choose one of {MODES}")
        given = ("w", *given_s)
        a = w if s is None else np.hstack([w, s])
        omega = self._mean(given, "omega", a, n) + self._affine(given, "omega")[2].sample(n, rng)
        return omega, self.w_mean + self.w_scale * w

    def conditional_mean(self, writhe, contexts) -> np.ndarray:
        """E[omega | w_i, s_i] for each row w_i of ``writhe`` (n, d_w), Eq. (12).

        ``contexts``: None (s marginalized), (d_s,) shared or (n, d_s) one per row.
        """
        w = np.atleast_2d(as_finite_array(writhe, "writhe", ndim=(1, 2), last=self.d_w))
        s = self._s_rows(contexts, len(w))
        w = (w - self.w_mean) / self.w_scale
        given = ("w",) if s is None else ("w", "s")
        return self._mean(given, "omega", w if s is None else np.hstack([w, s]), len(w))

    def sample_weights_given_writhe(self, writhe, context, *, rng: np.random.Generator):
        """omega ~ p(omega | w_i, s) for each row w_i of ``writhe`` (n, d_w), Eq. (12)."""
        w = np.atleast_2d(as_finite_array(writhe, "writhe", ndim=(1, 2), last=self.d_w))
        return self.sample(len(w), context, "conditioned", 1.0, w, rng=rng)[0]

    def condition_on_direction(self, direction: ArrayLike, values: ArrayLike, context=None
                               ) -> tuple[np.ndarray, np.ndarray]:
        """E[omega | u . w = v, s] and E[w | u . w = v, s] for each value v (Eq. (12)).

        Only the projection of the writhe on ``direction`` u (and the context) is given; the
        rest of the writhe follows its correlation with it.

        Parameters
        ----------
        direction : array_like, shape (d_w,)
            u, in writhe units (e.g. a unit vector e_k: the writhe component k).
        values : array_like, shape (m,)
        context : array_like, shape (d_s,), optional

        Returns
        -------
        omega : ndarray, shape (m, n_w)
        writhe : ndarray, shape (m, d_w)
            In writhe units; u . writhe equals ``values``.
        """
        u = as_finite_array(direction, "direction", ndim=1, last=self.d_w)
        v = as_finite_array(values, "values", ndim=(0, 1)).reshape(-1)
        g = self.gaussian
        row = np.zeros(g.dim)
        row[g.blocks["w"]] = u * self.w_scale  # u . w = u . w_mean + row . x
        cross = g.cov @ row
        aug = Gaussian(np.r_[g.mean, row @ g.mean],
                       np.block([[g.cov, cross[:, None]], [cross[None], row @ cross]]),
                       {**g.blocks, "y": [g.dim]}, 0.0)
        s = self._s(context)
        omega, writhe = [], []
        for val in v:
            given = {"y": [val - u @ self.w_mean]} | ({} if s is None else {"s": s})
            post = aug.condition(given)
            omega.append(post.mean[post.blocks["omega"]])
            writhe.append(self.w_mean + self.w_scale * post.mean[post.blocks["w"]])
        return np.array(omega), np.array(writhe)

    # ------------------------------------------------------------------ state
    def to_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """JSON-able meta and arrays (see :meth:`from_state`)."""
        meta = {"has_context": self.s_mean is not None}
        arrays = {"mean": self.gaussian.mean, "cov": self.gaussian.cov,
                  "w_mean": self.w_mean, "w_scale": self.w_scale}
        if self.s_mean is not None:
            arrays |= {"s_mean": self.s_mean, "s_scale": self.s_scale}
        return meta, arrays

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray], n_w: int,
                   what: str = "joint") -> WritheJoint:
        """Restore from :meth:`to_state` for ``n_w`` ProMP weights, every field checked."""
        r = StateReader(meta, arrays, what)
        w_mean = r.array("w_mean", (None,))
        w_scale = r.positive("w_scale", (len(w_mean),))
        s_mean = s_scale = None
        if r.value("has_context", bool):
            s_mean = r.array("s_mean", (None,))
            s_scale = r.positive("s_scale", (len(s_mean),))
        d_w, d_s = len(w_mean), 0 if s_mean is None else len(s_mean)
        dim = d_w + d_s + n_w
        mean = r.array("mean", (dim,))
        cov = r.covariance("cov", dim)
        blocks = {"w": slice(0, d_w), "omega": slice(d_w + d_s, dim)}
        if d_s:
            blocks["s"] = slice(d_w, d_w + d_s)
        return cls(Gaussian(mean, cov, blocks, 0.0), w_mean, w_scale, s_mean, s_scale)
