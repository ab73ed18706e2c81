"""Calibrated writhe conditioning: the conditioning value whose conditional mean has the writhe.

Conditioning the joint Gaussian of Eq. (22) on w = w* gives E[omega | w*, s], an affine function
of w*; the writhe of its trajectory, W(Psi E[omega | w*, s]) (Algorithm 3 on the decontextualized
positions, Eq. (16)), is not w*: the GLI is nonlinear in the path, and the linear fit of omega on
w attenuates where it is noisy. Measured along single writhe directions the realised writhe is
linear in the ask with gains 0.40-1.71 over five demo sets (docs/design.md, "Writhe targeting").

Calibration inverts that map: it finds the conditioning value v with W(Psi E[omega | v, s]) = w*
by Newton's method on F(v) = W(Psi E[omega | v, s]) - w*, with a forward-difference Jacobian
(one extra trajectory per writhe dimension and iteration), all rows of a batch at once.

Stop rule, per row, in units of the demonstrations' writhe standard deviation per component:
stop when max_k |F_k(v)| <= ``tol``; otherwise take the Newton step (pseudo-inverse of the
Jacobian, so a singular one still gives a step), capped at ``max_step`` in norm, and halve it up
to ``_BACKTRACKS`` times until the residual decreases; a row whose residual an iteration does not
lower by a tenth is stopped (stalled); every row stops after ``max_iter`` iterations. Each row
returns the best value found, the writhe its conditional mean achieves and the residual; a target
no conditional mean reaches (beyond the demonstrations' spread, or past a segment) gives the
closest one found, ``converged`` False, never a NaN.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array, as_positive_float, as_positive_int
from .errors import InvalidInputError
from .writhe_vector import chunk_writhe

__all__ = ["WritheCalibration", "WritheCalibrator", "newton_calibrate"]

#: Halvings of a Newton step before a row is declared stalled.
_BACKTRACKS = 4
#: A row whose residual an iteration does not lower below this share of its last is stopped.
_PROGRESS = 0.9
#: The per-row fields of :class:`WritheCalibration`, in order.
_ROW_FIELDS = ("target", "value", "achieved", "residual", "raw_residual", "iterations",
               "converged")


@dataclass(frozen=True)
class WritheCalibration:
    """Result of a calibrated conditioning (writhe units unless stated).

    Attributes
    ----------
    target : ndarray, shape (n, k)
        The writhe asked for.
    value : ndarray, shape (n, k)
        The conditioning value v found (the best one).
    achieved : ndarray, shape (n, k)
        The writhe of the trajectory of the conditional mean given v.
    residual : ndarray, shape (n,)
        max_k |achieved_k - target_k| / scale_k, in demonstrations' writhe SDs (inf if the
        writhe of every trial was not finite).
    raw_residual : ndarray, shape (n,)
        The same for the uncalibrated conditioning, v = target.
    iterations : ndarray of int, shape (n,)
        Newton iterations taken per row.
    converged : ndarray of bool, shape (n,)
        residual <= tol.
    tol : float
    """

    target: np.ndarray
    value: np.ndarray
    achieved: np.ndarray
    residual: np.ndarray
    raw_residual: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    tol: float


def _norm(r: np.ndarray) -> np.ndarray:
    """max_k |r_k| per row (the stop rule's and the reported residual), inf if not finite."""
    out = np.max(np.abs(r), axis=-1)
    return np.where(np.isfinite(out), out, np.inf)


def newton_calibrate(
    realised: Callable[[np.ndarray, np.ndarray], np.ndarray],
    target: np.ndarray,
    scale: np.ndarray,
    *,
    tol: float = 0.01,
    max_iter: int = 8,
    max_step: float = 1.0,
    fd_step: float = 1e-3,
) -> WritheCalibration:
    """Solve realised(v) = target row by row with damped Newton steps (module docstring).

    Parameters
    ----------
    realised : callable (v (m, k), rows (m,) int) -> (m, k)
        The writhe achieved by the conditional mean given v for the listed rows of the batch
        (rows index contexts); writhe units.
    target : ndarray, shape (n, k)
        Writhe asked for.
    scale : ndarray, shape (k,)
        Positive writhe scale per component (the demonstrations' SD): residuals, steps and the
        finite-difference step are measured in it.
    tol : float
        Stop when the residual is at most ``tol`` (in ``scale`` units).
    max_iter : int
        Newton iterations at most.
    max_step : float
        Largest Newton step, Euclidean norm in ``scale`` units (a trust region: the conditional
        mean is linear in v, the writhe only locally).
    fd_step : float
        Forward-difference step of the Jacobian, in ``scale`` units.

    Returns
    -------
    WritheCalibration

    Raises
    ------
    InvalidInputError
        A target that is not a finite (n, k) array, a scale that is not k positive numbers, or a
        non-positive ``tol``, ``max_step``, ``fd_step`` or negative ``max_iter``.
    """
    target = as_finite_array(target, "target", ndim=2)
    scale = as_finite_array(scale, "scale", ndim=1, last=target.shape[1])
    if np.any(scale <= 0):
        raise InvalidInputError(f"scale must be positive, got {scale}")
    tol, max_step = as_positive_float(tol, "tol"), as_positive_float(max_step, "max_step")
    fd_step = as_positive_float(fd_step, "fd_step")
    max_iter = as_positive_int(max_iter, "max_iter", minimum=0)
    t = target / scale
    n, k = t.shape
    every = np.arange(n)

    def f(u: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return np.asarray(realised(u * scale, rows), float) / scale - t[rows]

    u = t.copy()
    r = f(u, every)
    res = _norm(r)
    raw = res.copy()
    iters = np.zeros(n, dtype=int)
    active = np.isfinite(res) & (res > tol)  # nothing to step from where W is not finite
    for _ in range(max_iter):
        rows = every[active]
        if not rows.size:
            break
        m = rows.size
        # Forward-difference Jacobian of every active row, one batch of m * k trajectories.
        probe = np.repeat(u[rows], k, axis=0) + fd_step * np.tile(np.eye(k), (m, 1))
        fp = f(probe, np.repeat(rows, k)).reshape(m, k, k)
        jac = np.swapaxes((fp - r[rows][:, None, :]) / fd_step, 1, 2)  # [row, out, in]
        bad = ~np.isfinite(jac).all(axis=(1, 2))
        jac[bad] = np.eye(k)  # no derivative: a fixed-point step v <- v - F(v)
        step = -np.einsum("mij,mj->mi", np.linalg.pinv(jac, rcond=1e-8), r[rows])
        size = np.linalg.norm(step, axis=1)
        step *= np.minimum(1.0, max_step / np.maximum(size, 1e-300))[:, None]
        iters[rows] += 1
        before = res[rows].copy()
        pending = np.ones(m, dtype=bool)
        lam = 1.0
        for _ in range(_BACKTRACKS + 1):
            idx = rows[pending]
            trial = u[idx] + lam * step[pending]
            rt = f(trial, idx)
            nt = _norm(rt)
            better = nt < res[idx]
            won = idx[better]
            u[won], r[won], res[won] = trial[better], rt[better], nt[better]
            pending[np.flatnonzero(pending)[better]] = False
            if not pending.any():
                break
            lam *= 0.5
        # Stalled: no step lowered the residual by a tenth (a target out of reach, where more
        # iterations only creep towards the bound; the best value found is kept).
        active[rows[res[rows] > _PROGRESS * before]] = False
        active &= res > tol
    achieved = (r + t) * scale
    return WritheCalibration(target, u * scale, achieved, res, raw, iters,
                             res <= tol, float(tol))


class WritheCalibrator:
    """Calibrated conditioning of :class:`~model.writhe_promp.WritheProMP` (a mixin).

    Needs the fitted ``promp_``, ``joint_`` and the methods ``_check_fitted`` and
    ``writhe_vectors`` of the estimator.
    """

    def _context_rows(self, context, n: int) -> np.ndarray | None:
        if context is None:
            return None
        c = as_finite_array(context, "context", ndim=(0, 1, 2))
        c = c.reshape(1, -1) if c.ndim < 2 else c
        if len(c) not in (1, n):
            raise InvalidInputError(f"per-row contexts need {n} rows, got {len(c)}")
        return np.broadcast_to(c, (n, c.shape[1]))

    def _realised(self, omega: np.ndarray, contexts: np.ndarray | None) -> np.ndarray:
        """The model's writhe of the trajectories of weights ``omega`` (n, n_w), one context
        per row: :meth:`writhe_vectors` of their positions on the demos' grid, computed in
        weight space. Removing the context's effect (Eq. (16)) subtracts
        Psi K (s - mu_s) from the positions, i.e. K (s - mu_s) from the weights, and only the
        positions are evaluated (the Newton loop's cost is this function)."""
        gain = getattr(self, "context_gain_", None)
        if (gain is None) != (contexts is None):  # the checks and errors of writhe_vectors
            return self.writhe_vectors(self.promp_.trajectory(omega)[0], contexts)
        if gain is not None:
            omega = omega - (np.asarray(contexts, float) - self.context_mean_) @ gain.T
        p = self.promp_
        pos = p._eval(np.atleast_2d(omega), p._phi(None, None, 0))
        cw = chunk_writhe(pos, self.segments_, self.n_chunks_)
        return self.writhe_basis_.transform(cw.reshape(len(cw), -1))

    def calibrate_writhe(
        self,
        writhe: ArrayLike,
        context: ArrayLike | None = None,
        *,
        tol: float = 0.01,
        max_iter: int = 8,
    ) -> WritheCalibration:
        """Conditioning values v whose conditional mean trajectory has the asked writhe.

        Solves W(Psi E[omega | v, s]) = w* per row by damped Newton steps
        (:mod:`model.writhe_calibration`; W: :meth:`writhe_vectors`, decontextualized with the
        row's context). Sampling ``mode="conditioned"`` with ``calibrate=True`` then draws
        omega ~ p(omega | v, s).

        Parameters
        ----------
        writhe : array_like, shape (writhe_dim_,) or (n, writhe_dim_)
            The writhe w* asked for, in the units of ``writhe_``.
        context : array_like, shape (n_context,) or (n, n_context), optional
        tol : float, default 0.01
            Stop when every component is within ``tol`` demonstrations' writhe SDs.
        max_iter : int, default 8

        Returns
        -------
        WritheCalibration
            ``residual`` > ``tol`` (``converged`` False) where the target is out of reach:
            ``value`` is then the best found.
        """
        self._check_fitted()
        w = np.atleast_2d(as_finite_array(writhe, "writhe", ndim=(1, 2),
                                          last=self.joint_.d_w))
        ctx = self._context_rows(context, len(w))
        # Equal (target, context) rows have one solution: solve each distinct row once (a
        # batch that asks one writhe in one context costs one solve, not n).
        key = w if ctx is None else np.hstack([w, ctx])
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1)
        ctx_u = None if ctx is None else ctx[first]

        def realised(v: np.ndarray, rows: np.ndarray) -> np.ndarray:
            c = None if ctx_u is None else ctx_u[rows]
            return self._realised(self.joint_.conditional_mean(v, c), c)

        cal = newton_calibrate(realised, w[first], self.joint_.w_scale, tol=tol,
                               max_iter=max_iter)
        return WritheCalibration(*(getattr(cal, f)[inverse] for f in _ROW_FIELDS), tol=cal.tol)

    def _calibrate_direction(self, direction: np.ndarray, values: np.ndarray, context,
                             tol: float = 0.01, max_iter: int = 8) -> WritheCalibration:
        """Values v of u . w whose E[omega | u . w = v, s] trajectory has u . W = ``values``."""
        u = np.asarray(direction, float)

        def realised(v: np.ndarray, rows: np.ndarray) -> np.ndarray:
            omega = self.joint_.condition_on_direction(u, v[:, 0], context)[0]
            return (self._realised(omega, None if context is None else
                                   np.broadcast_to(context, (len(v), np.size(context))))
                    @ u)[:, None]

        scale = np.array([np.linalg.norm(u * self.joint_.w_scale)])
        return newton_calibrate(realised, np.asarray(values, float)[:, None], scale, tol=tol,
                                max_iter=max_iter)
