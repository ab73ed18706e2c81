"""Evaluating a fitted ProMP: trajectories (Eq. (1)), their covariance (Eq. (3)), the block
design matrix Psi^T, and curvature from analytic derivatives (Eqs. (4)-(5)).

Time enters through the phase z = t / T (t from 0 s, T the duration), so derivatives with
respect to time are the analytic basis derivatives divided by T (and T^2). The weight vector is
stacked per DoF, ``omega[d * n_basis + b]``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array, as_increasing_times, as_positive_float
from .curvature import Curvature, curvature_from_derivatives
from .errors import InvalidInputError, NotFittedError

__all__ = ["PrompEvaluation"]


class PrompEvaluation:
    """Evaluation methods of :class:`~model.promp.ProMP` (a mixin).

    Needs the fitted ``basis_``, ``n_dofs_``, ``mean_``, ``cov_``, ``noise_cov_``, ``times_``
    and ``duration_`` of the estimator.
    """

    def _check_fitted(self):
        if not hasattr(self, "mean_"):
            raise NotFittedError("this ProMP is not fitted yet; call fit(demos) first")

    def _times(self, times, duration) -> tuple[np.ndarray, float]:
        self._check_fitted()
        T = self.duration_ if duration is None else as_positive_float(duration, "duration")
        if times is None:
            return self.times_ * (T / self.duration_), T
        return as_increasing_times(np.atleast_1d(times), "times"), T

    def _phi(self, times, duration, derivative: int) -> np.ndarray:
        """d^k Phi / dt^k at ``times`` (s): shape (n_steps, n_basis), units 1/s^k."""
        if isinstance(derivative, bool) or derivative not in (0, 1, 2):
            raise InvalidInputError(f"derivative must be 0, 1 or 2, got {derivative!r}")
        t, T = self._times(times, duration)
        return self.basis_(t / T)[derivative] / T**derivative

    def design(
        self, times: ArrayLike | None, duration: float | None = None, derivative: int = 0
    ) -> np.ndarray:
        """Block design matrix Psi^T of Eq. (1), shape (n_steps * n_dofs, n_w).

        Row ``t * n_dofs + d`` holds Psi_t^T's row d, so ``design(...) @ omega`` reshaped to
        (n_steps, n_dofs) is the trajectory (derivative k: its k-th time derivative, per s^k).
        """
        return self._block(self._phi(times, duration, derivative))

    def _block(self, phi: np.ndarray) -> np.ndarray:
        """Stack Psi_t^T = I_d kron Phi_t^T for each row of ``phi`` (n_steps, n_basis)."""
        eye = np.eye(self.n_dofs_)
        return np.einsum("de,tb->tdeb", eye, phi).reshape(len(phi) * self.n_dofs_, -1)

    def _weights_array(self, weights) -> np.ndarray:
        n_w = self.n_dofs_ * self.basis_.n_basis
        return as_finite_array(weights, "weights", ndim=(1, 2), last=n_w)

    def _eval(self, w2: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Trajectories (n, n_steps, n_dofs) of weights (n, n_w): one matrix product."""
        y = w2.reshape(-1, self.basis_.n_basis) @ phi.T
        return y.reshape(len(w2), self.n_dofs_, len(phi)).transpose(0, 2, 1)

    def trajectory(
        self, weights: ArrayLike, times: ArrayLike | None = None, duration: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations of weight vectors, Eq. (1) and derivatives.

        Parameters
        ----------
        weights : array_like, shape (n_w,) or (n_samples, n_w)
        times : array_like, shape (n_steps,), optional
            Times (s) from 0; default ``times_`` (rescaled to ``duration``).
        duration : float, optional
            Duration T (s) the phase spans; default ``duration_``.

        Returns
        -------
        pos, vel, acc : numpy.ndarray, each (n_samples, n_steps, n_dofs) or (n_steps, n_dofs)
            In m, m/s, m/s^2 (rad for joint DoFs).
        """
        self._check_fitted()
        w = self._weights_array(weights)
        t, T = self._times(times, duration)
        phis = self.basis_(t / T)
        out = tuple(self._eval(np.atleast_2d(w), p / T**k) for k, p in enumerate(phis))
        return tuple(o[0] for o in out) if w.ndim == 1 else out

    def mean_trajectory(
        self, times: ArrayLike | None = None, duration: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations of the mean weights, each (n_steps, n_dofs)."""
        self._check_fitted()
        return self.trajectory(self.mean_, times, duration)

    def trajectory_covariance(
        self,
        times: ArrayLike | None = None,
        duration: float | None = None,
        derivative: int = 0,
        noise: bool = True,
    ) -> np.ndarray:
        """Per-step covariance Psi_t^T Sigma_omega Psi_t (+ Sigma_y), Eq. (3).

        Parameters
        ----------
        times, duration
            As in :meth:`trajectory`.
        derivative : int
            0 positions (m^2), 1 velocities (m^2/s^2), 2 accelerations (m^2/s^4).
        noise : bool
            Add the observation noise Sigma_y (positions only), as in Eq. (3).

        Returns
        -------
        numpy.ndarray, shape (n_steps, n_dofs, n_dofs)
        """
        phi = self._phi(times, duration, derivative)
        nb, D = self.basis_.n_basis, self.n_dofs_
        S = self.cov_.reshape(D, nb, D, nb)
        cov = np.einsum("tb,dbec,tc->tde", phi, S, phi, optimize=True)
        if derivative == 0 and noise:
            cov = cov + self.noise_cov_
        return cov

    def curvature(
        self,
        times: ArrayLike | None = None,
        weights: ArrayLike | None = None,
        duration: float | None = None,
        **kw,
    ) -> Curvature:
        """Curvature of a trajectory from analytic derivatives, Eqs. (4)-(5).

        ``weights`` (n_w,) default the mean; needs 2 or 3 DoFs (Cartesian positions).
        ``kw`` goes to :func:`~model.curvature.curvature_from_derivatives`.
        """
        self._check_fitted()
        if self.n_dofs_ not in (2, 3):
            raise InvalidInputError(f"curvature needs 2 or 3 DoFs, the ProMP has {self.n_dofs_}")
        w = self.mean_ if weights is None else as_finite_array(weights, "weights", ndim=1)
        pos, vel, acc = self.trajectory(w, times, duration)
        return curvature_from_derivatives(pos, vel, acc, **kw)
