"""Probabilistic movement primitives (Eqs. (1)-(3)).

y_t = Psi_t^T omega + eps_y with Psi_t^T = I_d kron Phi_t^T (Eq. (1)): the weight vector
omega (n_w = n_dofs * n_basis) is stacked per DoF, ``omega[d * n_basis + b]``. Time enters
through the phase z = t / T of each demo (t from 0 s, T its duration), so demos of different
length and duration share one basis; derivatives with respect to time are the analytic basis
derivatives divided by T (and T^2).

Evaluation (trajectories, Eq. (3), curvature): :mod:`model.promp_evaluation`; the fitted state:
:mod:`model.promp_state`.

Estimation: per-demo weights by ridge least squares, (Phi^T Phi + ridge I)^-1 Phi^T y, in one
batched solve; mu_omega the sample mean; Sigma_omega the maximum-likelihood sample covariance
(1 / n_demos) plus ``cov_regularization`` * I (a covariance of N demos has rank <= N - 1);
Sigma_y the ML covariance of the fit residuals over all demos and steps (Eq. (2)-(3)). When the
demonstrations start and/or end at rest (``rest="auto"``), each demo's weights are the ridge fit
within the null space of the rest constraints H omega = 0 (zero velocity and acceleration
there, :mod:`model.rest`) and the jitter is added within it, so every mean and sample starts and
ends at rest too.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import linalg
from sklearn.base import BaseEstimator

from ._validation import (
    as_demos,
    as_nonnegative_float,
    as_positive_int,
    as_via_points,
)
from .basis import RBFBasis
from .errors import (
    InsufficientDataError,
    InvalidInputError,
    NotFittedError,
    SingularCovarianceError,
)
from .gaussian import Gaussian
from .promp_evaluation import PrompEvaluation
from .promp_state import PrompState
from .rest import rest_ends, rest_matrix, rest_null_space

__all__ = ["ProMP"]

Demos = ArrayLike | Sequence[ArrayLike]
Times = ArrayLike | Sequence[ArrayLike] | None


class ProMP(PrompEvaluation, PrompState, BaseEstimator):
    """ProMP over n_dofs dimensions with normalized Gaussian RBFs in phase (Eqs. (1)-(3)).

    Parameters
    ----------
    n_basis : int
        Basis functions per DoF.
    ridge : float
        Ridge term added to Phi^T Phi in the per-demo weight fit (absolute, like
        ``movement_primitives``' ``lmbda``). The default basis is wide (smooth curvature), which
        makes Phi^T Phi ill-conditioned (cond ~ 1e13): with a negligible ridge (1e-8) the weights
        of demos 0.2 m across reach thousands of metres in directions that cancel (weight
        covariance trace ~ 1e3-1e4 m^2). The default 1e-6 cuts that by ~50x while keeping the
        curvature of a fitted circle within 0.5% and the reconstruction error near 1 mm; 1e-4
        tames the weights fully (trace ~ 1 m^2) but biases curvature by a few percent.
    cov_regularization : float
        Added to the diagonal of the weight covariance (units of the weights squared, m^2).
    width : float, optional
        RBF standard deviation in phase units (see :class:`~model.basis.RBFBasis`).
    rest : str, default "auto"
        Ends at which the weights are constrained to rest (:data:`model.rest.REST_MODES`):
        ``"auto"`` the ends at which the demonstrations rest (:func:`model.rest.demos_at_rest`),
        ``"both"``, ``"start"``, ``"end"``, or ``"none"`` (off).
    rest_order : int, default 2
        1: zero velocity at those ends; 2: zero velocity and acceleration (docs/design.md,
        "Plans at rest").

    Attributes
    ----------
    basis_ : RBFBasis
    n_dofs_ : int
    weights_ : numpy.ndarray, shape (n_demos, n_dofs * n_basis)
    mean_ : numpy.ndarray, shape (n_w,)
    cov_ : numpy.ndarray, shape (n_w, n_w)
    noise_cov_ : numpy.ndarray, shape (n_dofs, n_dofs)
    duration_ : float
        Mean demo duration (s); the default duration of generated trajectories.
    times_ : numpy.ndarray, shape (n_steps_,)
        The demos' time grid (s): their mean grid when all have equal length, else a uniform
        grid over [0, duration_] with the mean number of steps.
    n_steps_ : int
    rest_ends_ : tuple of str
        The ends (``"start"``, ``"end"``) ``mean_`` and ``cov_`` are conditioned to rest at.
    """

    def __init__(
        self,
        n_basis: int = 20,
        *,
        ridge: float = 1e-6,
        cov_regularization: float = 1e-6,
        width: float | None = None,
        rest: str = "auto",
        rest_order: int = 2,
    ):
        self.n_basis = n_basis
        self.ridge = ridge
        self.cov_regularization = cov_regularization
        self.width = width
        self.rest = rest
        self.rest_order = rest_order

    # ----------------------------------------------------------------- fitting
    def _basis(self) -> RBFBasis:
        return self.basis_ if hasattr(self, "basis_") else RBFBasis(self.n_basis, self.width)

    def _solve_weights(self, basis: RBFBasis, ts, ys, null: np.ndarray):
        """Batched ridge LS within span(null): weights (n_demos, n_w), residuals (n, n_max, d).

        ``null`` (n_basis, m) is an orthonormal basis of the allowed weights of one DoF (the
        rest constraints' null space, or the identity): omega_d = null @ z_d, with z_d the ridge
        fit of the reduced basis Phi @ null (||omega_d|| = ||z_d||, so the ridge is unchanged).
        """
        ridge = as_nonnegative_float(self.ridge, "ridge")
        nb, m = null.shape
        n_max, n_dofs, N = max(len(y) for y in ys), ys[0].shape[1], len(ys)
        reg = ridge * np.eye(m)
        if all(t is ts[0] or np.array_equal(t, ts[0]) for t in ts):
            # One phase grid: one Gram matrix, every demo and DoF a column of one solve.
            Phi = basis(ts[0] / ts[0][-1])[0] @ null
            Y = np.stack(ys)  # (N, n, n_dofs)
            rhs = Phi.T @ Y.transpose(1, 0, 2).reshape(len(Phi), N * n_dofs)
            Z = linalg.solve(Phi.T @ Phi + reg, rhs, assume_a="pos")  # (m, N * n_dofs)
            Z = Z.reshape(m, N, n_dofs).transpose(1, 0, 2)  # (N, m, n_dofs)
            W = null @ Z  # (N, nb, n_dofs)
            return W.transpose(0, 2, 1).reshape(N, n_dofs * nb), Y - Phi @ Z
        # Zero-padded rows add nothing to Phi^T Phi or Phi^T y, so ragged demos batch exactly.
        Phi = np.zeros((N, n_max, m))
        Y = np.zeros((N, n_max, n_dofs))
        for k, (t, y) in enumerate(zip(ts, ys, strict=True)):
            Phi[k, : len(t)] = basis(t / t[-1])[0] @ null
            Y[k, : len(t)] = y
        PhiT = np.swapaxes(Phi, 1, 2)
        Z = np.linalg.solve(PhiT @ Phi + reg, PhiT @ Y)  # (N, m, n_dofs)
        W = null @ Z
        return np.swapaxes(W, 1, 2).reshape(N, n_dofs * nb), Y - Phi @ Z

    def _null(self) -> np.ndarray:
        """Allowed weights of one DoF: the rest null space once fitted, else everything."""
        if hasattr(self, "rest_ends_"):
            return rest_null_space(self.basis_, self.rest_ends_, self.rest_order)
        return np.eye(as_positive_int(self.n_basis, "n_basis"))

    def _check_demos(self, demos, times):
        ts, ys = as_demos(demos, times)
        nb = as_positive_int(self.n_basis, "n_basis")
        for k, y in enumerate(ys):
            if len(y) < nb:
                raise InsufficientDataError(
                    f"demos[{k}] has {len(y)} steps, fewer than n_basis={nb}; "
                    f"use fewer basis functions or more samples"
                )
        if hasattr(self, "n_dofs_") and ys[0].shape[1] != self.n_dofs_:
            raise InvalidInputError(f"demos have {ys[0].shape[1]} DoFs, the model {self.n_dofs_}")
        return ts, ys

    def weights(self, demos: Demos, times: Times = None) -> np.ndarray:
        """Ridge least-squares weights of each demo, shape (n_demos, n_dofs * n_basis).

        ``demos`` and ``times`` as in :meth:`fit`.
        """
        ts, ys = self._check_demos(demos, times)
        return self._solve_weights(self._basis(), ts, ys, self._null())[0]

    def fit(self, demos: Demos, times: Times = None) -> ProMP:
        """Fit (mu_omega, Sigma_omega, Sigma_y) of Eqs. (1)-(2) by maximum likelihood.

        Parameters
        ----------
        demos : array_like (n_demos, n_steps, n_dofs) or list of (n_steps_i, n_dofs)
            Demonstrated trajectories (m or rad), n_demos >= 2, n_steps_i >= n_basis.
        times : None, (n_steps,), (n_demos, n_steps) or list of (n_steps_i,)
            Sample times (s) of each demo, strictly increasing; each demo's phase runs from
            its first to its last time. None: uniform over [0, 1] s.

        Returns
        -------
        ProMP
            self, fitted.
        """
        for attr in ("basis_", "n_dofs_", "rest_ends_"):
            self.__dict__.pop(attr, None)
        ts, ys = self._check_demos(demos, times)
        if len(ys) < 2:
            raise InsufficientDataError(f"fitting a ProMP needs >= 2 demos, got {len(ys)}")
        reg = as_nonnegative_float(self.cov_regularization, "cov_regularization")
        basis = RBFBasis(self.n_basis, self.width)
        ends = rest_ends(self.rest, ts, ys)
        null = rest_null_space(basis, ends, self.rest_order)
        W, resid = self._solve_weights(basis, ts, ys, null)
        n_steps = np.array([len(t) for t in ts])
        self.basis_ = basis
        self.n_dofs_ = ys[0].shape[1]
        self.rest_ends_ = ends
        self.weights_ = W
        self.mean_ = W.mean(axis=0)
        self.cov_ = np.cov(W, rowvar=False, bias=True) + reg * self.weight_projector()
        r = resid.reshape(-1, self.n_dofs_)
        self.noise_cov_ = r.T @ r / n_steps.sum()
        self.duration_ = float(np.mean([t[-1] for t in ts]))
        if np.all(n_steps == n_steps[0]):
            self.times_ = np.mean(ts, axis=0)
        else:
            self.times_ = np.linspace(0.0, self.duration_, int(round(n_steps.mean())))
        self.n_steps_ = len(self.times_)
        return self

    def rest_matrix(self) -> np.ndarray:
        """H of :mod:`model.rest` for ``rest_ends_``: ``H @ omega = 0`` is rest at those ends.

        Returns
        -------
        ndarray, shape (n_constraints, n_dofs * n_basis)
            Rows: phase derivatives of orders 1..``rest_order`` at each end, for every DoF.
        """
        if not hasattr(self, "rest_ends_"):
            raise NotFittedError("this ProMP is not fitted yet; call fit(demos) first")
        return rest_matrix(self.basis_, self.n_dofs_, self.rest_ends_, self.rest_order)

    def weight_projector(self) -> np.ndarray:
        """Orthogonal projector onto the weights that satisfy the rest constraints.

        Returns
        -------
        ndarray, shape (n_w, n_w)
            I_d kron N N^T with N from :func:`model.rest.rest_null_space`; the identity when
            no end rests. ``cov_`` is supported on its range.
        """
        if not hasattr(self, "rest_ends_"):
            raise NotFittedError("this ProMP is not fitted yet; call fit(demos) first")
        null = self._null()
        return np.kron(np.eye(self.n_dofs_), null @ null.T)

    # ---------------------------------------------------------------- sampling
    def weight_distribution(self) -> Gaussian:
        """The weight distribution N(mu_omega, Sigma_omega) of Eq. (2)."""
        self._check_fitted()
        return Gaussian(self.mean_, self.cov_)

    def sample_weights(self, n: int, *, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` weight vectors from Eq. (2), shape (n, n_w), with the Generator ``rng``."""
        return self.weight_distribution().sample(n, rng)

    def sample(
        self,
        n: int,
        *,
        rng: np.random.Generator,
        times: ArrayLike | None = None,
        duration: float | None = None,
    ) -> np.ndarray:
        """Sample ``n`` trajectories' positions (n, n_steps, n_dofs), without Sigma_y noise."""
        w = self.sample_weights(n, rng=rng)
        return self._eval(w, self._phi(times, duration, 0))

    def condition_via_points(self, via_points: Iterable) -> ProMP:
        """Condition on passing through via-points (Eq. (12) applied to y_t = Psi_t^T omega).

        Parameters
        ----------
        via_points : iterable of (t, y, cov)
            t in s within [0, duration_]; y (n_dofs,) position; cov (n_dofs, n_dofs) or a
            scalar variance (times I). All via-points are conditioned on at once.

        Returns
        -------
        ProMP
            A copy with the conditioned ``mean_`` and ``cov_`` (``weights_`` unchanged).
        """
        self._check_fitted()
        times, ys, covs = as_via_points(via_points, self.n_dofs_, self.duration_)
        H = self._block(self.basis_(times / self.duration_)[0])  # rows (via-point, DoF)
        S_wy = self.cov_ @ H.T
        joint = Gaussian(
            np.concatenate([self.mean_, H @ self.mean_]),
            np.block([[self.cov_, S_wy], [S_wy.T, H @ S_wy + linalg.block_diag(*covs)]]),
            blocks={"w": slice(0, len(self.mean_)), "y": slice(len(self.mean_), None)},
        )
        # Exact via-points (cov 0) need the jitter; otherwise it would bias the result.
        try:
            post = joint.condition({"y": ys}, regularization=0.0)
        except SingularCovarianceError:
            post = joint.condition({"y": ys})
        out = copy.copy(self)
        out.mean_, out.cov_ = post.mean, post.cov
        return out
