"""The joint Gaussian over [w; s; omega] of Eq. (22) and its conditionals (Eq. (12)).

w (writhe) and s (context) are z-scored per column before the fit (a column with no spread
keeps scale 1), so one relative regularizer suits both whatever their units. The covariance is
the maximum-likelihood one plus diag(lambda_ws I, lambda_omega I): lambda_ws = ``regularization``
(a fraction of each standardized column's unit variance), lambda_omega = ``cov_regularization``
(m^2, the ProMP's). The result is positive definite, so every conditional is a Cholesky solve of
one consistent distribution, and drawing w ~ p(w|s) then omega ~ p(omega|w,s) gives exactly the
law of omega ~ p(omega|s). Conditioning on [w; s] equals a ridge regression of omega on the
standardized [w; s] with penalty n_demos * lambda_ws; when n_demos - 1 < dim [w; s] that penalty,
not the data, fixes the answer.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from ._validation import as_finite_array, check_rng
from .errors import InvalidInputError
from .gaussian import Gaussian

__all__ = ["WritheJoint"]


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
        self.w_mean, self.w_scale = np.asarray(w_mean), np.asarray(w_scale)
        self.s_mean = None if s_mean is None else np.asarray(s_mean)
        self.s_scale = None if s_scale is None else np.asarray(s_scale)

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
            cov_regularization: float = 1e-6) -> WritheJoint:
        """Fit Eq. (22) to the demos' writhe (n, d_w), contexts (n, d_s) or None, weights (n, n_w).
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
        jitter = np.r_[np.full(d_a, regularization), np.full(om.shape[1], cov_regularization)]
        cov = np.cov(x, rowvar=False, bias=True) + np.diag(jitter)
        blocks = {"w": slice(0, w.shape[1]), "omega": slice(d_a, None)}
        if contexts is not None:
            blocks["s"] = slice(w.shape[1], d_a)
        return cls(Gaussian(x.mean(axis=0), cov, blocks, 0.0), w_mean, w_scale, s_mean, s_scale)

    # ------------------------------------------------------------- conversion
    def _w(self, writhe) -> np.ndarray:
        w = np.atleast_2d(as_finite_array(writhe, "writhe", ndim=(1, 2), last=self.d_w))
        return (w - self.w_mean) / self.w_scale

    def _s(self, context) -> np.ndarray | None:
        if context is None:
            return None
        if self.s_mean is None:
            raise InvalidInputError("the model was fitted without contexts; pass context=None")
        c = as_finite_array(context, "context", ndim=(0, 1)).reshape(-1)
        if c.size != self.d_s:
            raise InvalidInputError(f"context has {c.size} entries, expected {self.d_s}")
        return (c - self.s_mean) / self.s_scale

    def _given_context(self, context) -> Gaussian:
        s = self._s(context)
        return self.gaussian if s is None else self.gaussian.condition({"s": s})

    # ---------------------------------------------------------- distributions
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

    def condition_on_component(self, k: int, values, context=None):
        """E[omega | w_k = v, s] and E[w | w_k = v, s] for each value v (Eq. (12)).

        Only component k (and the context) is given; the other writhe components follow their
        correlation with it.

        Returns
        -------
        omega : ndarray, shape (n_values, n_w)
        writhe : ndarray, shape (n_values, d_w)
            In writhe units; column k equals ``values``.
        """
        g = self.gaussian
        s = self._s(context)
        idx = int(g.blocks["w"][k])
        given_idx = np.r_[idx, g.blocks["s"]] if s is not None else np.array([idx])
        rest = np.setdiff1d(np.arange(g.dim), given_idx)
        w_pos = np.searchsorted(rest, np.delete(g.blocks["w"], k))
        o_pos = np.searchsorted(rest, g.blocks["omega"])
        omega, writhe = [], []
        for v in np.atleast_1d(np.asarray(values, dtype=float)):
            given = {(idx,): [(v - self.w_mean[k]) / self.w_scale[k]]}
            if s is not None:
                given["s"] = s
            mean = g.condition(given).mean
            w = np.insert(mean[w_pos], k, (v - self.w_mean[k]) / self.w_scale[k])
            omega.append(mean[o_pos])
            writhe.append(self.w_mean + self.w_scale * w)
        return np.array(omega), np.array(writhe)

    def _gain(self, given: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gain Sigma_tg Sigma_gg^-1 and conditional covariance of ``target`` given ``given``."""
        cov = self.gaussian.cov
        factor = linalg.cho_factor(cov[np.ix_(given, given)], lower=True)
        cross = cov[np.ix_(given, target)]
        gain = linalg.cho_solve(factor, cross).T
        cond = cov[np.ix_(target, target)] - gain @ cross
        return gain, 0.5 * (cond + cond.T)

    def sample_per_context(self, contexts, writhe_scale: float | None,
                           rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None]:
        """One draw for each row of ``contexts`` (n, d_s), Eq. (12) batched.

        Every conditional covariance is shared by all contexts and every conditional mean is
        affine in the context, so each gain is factorized once for all rows.

        Parameters
        ----------
        contexts : array_like, shape (n, d_s)
        writhe_scale : float or None
            None: omega_i ~ p(omega | s_i) (``baseline``). Otherwise
            w_i ~ N(mu_{w|s_i}, writhe_scale * Sigma_{w|s}), then omega_i ~ p(omega | w_i, s_i).
        rng : numpy.random.Generator

        Returns
        -------
        omega : ndarray, shape (n, n_w)
        writhe : ndarray, shape (n, d_w) or None
        """
        rng = check_rng(rng)
        if self.s_mean is None:
            raise InvalidInputError("the model was fitted without contexts; pass context=None")
        c = as_finite_array(contexts, "contexts", ndim=2, last=self.d_s)
        s = (c - self.s_mean) / self.s_scale
        g = self.gaussian
        iw, is_, io = g.blocks["w"], g.blocks["s"], g.blocks["omega"]
        zeros = np.zeros(len(io))
        if writhe_scale is None:
            gain, cov = self._gain(is_, io)
            noise = Gaussian(zeros, cov, regularization=0.0).sample(len(s), rng)
            return g.mean[io] + (s - g.mean[is_]) @ gain.T + noise, None
        gain_w, cov_w = self._gain(is_, iw)
        spread = Gaussian(np.zeros(len(iw)), cov_w, regularization=0.0).sample(len(s), rng)
        w = g.mean[iw] + (s - g.mean[is_]) @ gain_w.T + np.sqrt(writhe_scale) * spread
        ia = np.concatenate([iw, is_])
        gain, cov = self._gain(ia, io)
        noise = Gaussian(zeros, cov, regularization=0.0).sample(len(s), rng)
        omega = g.mean[io] + (np.hstack([w, s]) - g.mean[ia]) @ gain.T + noise
        return omega, self.w_mean + self.w_scale * w

    def sample_weights_given_writhe(self, writhe, context, rng: np.random.Generator):
        """omega ~ p(omega | w_i, s) for each row w_i of ``writhe`` (n, d_w), Eq. (12).

        Vectorized: the conditional covariance is shared and the mean is affine in w, so the
        gain Sigma_{omega a} Sigma_a^-1 is factorized once for all rows.
        """
        rng = check_rng(rng)
        w = self._w(writhe)
        s = self._s(context)
        a = w if s is None else np.hstack([w, np.tile(s, (len(w), 1))])
        g = self.gaussian
        ia = np.concatenate([g.blocks["w"]] + ([g.blocks["s"]] if s is not None else []))
        io = g.blocks["omega"]
        factor = linalg.cho_factor(g.cov[np.ix_(ia, ia)], lower=True)
        gain = linalg.cho_solve(factor, g.cov[np.ix_(ia, io)]).T
        cov = g.cov[np.ix_(io, io)] - gain @ g.cov[np.ix_(ia, io)]
        noise = Gaussian(np.zeros(len(io)), 0.5 * (cov + cov.T), regularization=0.0)
        return g.mean[io] + (a - g.mean[ia]) @ gain.T + noise.sample(len(a), rng)
