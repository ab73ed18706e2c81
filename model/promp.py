"""Probabilistic movement primitives (Eqs. (1)-(3)).

y_t = Psi_t^T omega + eps_y with Psi_t^T = I_d kron Phi_t^T (Eq. (1)): the weight vector
omega (n_w = n_dofs * n_basis) is stacked per DoF, ``omega[d * n_basis + b]``. Time enters
through the phase z = t / T of each demo (t from 0 s, T its duration), so demos of different
length and duration share one basis; derivatives with respect to time are the analytic basis
derivatives divided by T (and T^2).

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
    as_finite_array,
    as_increasing_times,
    as_nonnegative_float,
    as_positive_float,
    as_positive_int,
    as_via_points,
)
from .basis import RBFBasis
from .curvature import Curvature, curvature_from_derivatives
from .errors import (
    InsufficientDataError,
    InvalidInputError,
    NotFittedError,
    SingularCovarianceError,
)
from .gaussian import Gaussian
from .rest import REST_MODES, rest_ends, rest_matrix, rest_null_space
from .state import StateReader

__all__ = ["ProMP"]

Demos = ArrayLike | Sequence[ArrayLike]
Times = ArrayLike | Sequence[ArrayLike] | None


class ProMP(BaseEstimator):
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

    # -------------------------------------------------------------- evaluation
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

    # ------------------------------------------------------------------ state
    def to_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """The fitted state: JSON-able ``meta`` and float ``arrays`` (see :meth:`from_state`)."""
        self._check_fitted()
        meta = {
            "params": self.get_params(),
            "n_dofs": int(self.n_dofs_),
            "rest_ends": list(self.rest_ends_),
        }
        arrays = {
            "weights": self.weights_,
            "mean": self.mean_,
            "cov": self.cov_,
            "noise_cov": self.noise_cov_,
            "times": self.times_,
            "duration": np.asarray(self.duration_, dtype=float),
        }
        return meta, arrays

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray], what: str = "promp") -> ProMP:
        """A fitted ProMP from :meth:`to_state`'s output, every field checked.

        Raises
        ------
        InvalidInputError
            Naming the field that is missing, of the wrong type or shape, NaN/inf, out of
            range (durations <= 0, empty or non-increasing time grids, absurd sizes) or not a
            symmetric PSD covariance.
        """
        r = StateReader(meta, arrays, what)
        p = StateReader(r.value("params", dict), {}, f"{what} params")
        promp = cls(
            p.integer("n_basis", 1, 10_000),
            ridge=p.number("ridge", 0.0),
            cov_regularization=p.number("cov_regularization", 0.0),
            width=p.number("width", 0.0, allow_none=True),
            rest=p.choice("rest", REST_MODES),
            rest_order=p.integer("rest_order", 1, 2),
        )
        if promp.width is not None and promp.width <= 0:
            raise p.fail("'width' must be > 0")
        unknown = set(r.meta_values["params"]) - set(promp.get_params())
        if unknown:
            raise p.fail(f"unknown parameters {sorted(unknown)}")
        n_dofs = r.integer("n_dofs", 1, 1_000)
        n_w = n_dofs * promp.n_basis
        ends = r.value("rest_ends", list)
        if any(e not in ("start", "end") for e in ends) or len(set(ends)) != len(ends):
            raise r.fail(f"'rest_ends' must list distinct 'start'/'end', got {ends!r}")
        weights = r.array("weights", (None, n_w))
        if len(weights) < 2:
            raise r.fail("array 'weights' needs the weights of >= 2 demonstrations")
        duration = float(r.positive("duration", ()))
        times = r.increasing_times("times")
        if times[-1] > duration * (1 + 1e-9):
            raise r.fail(f"time grid ends at {times[-1]} s, after the duration {duration} s")
        promp.basis_ = RBFBasis(promp.n_basis, promp.width)
        promp.n_dofs_ = n_dofs
        promp.rest_ends_ = tuple(ends)
        promp.weights_ = weights
        promp.mean_ = r.array("mean", (n_w,))
        promp.cov_ = r.covariance("cov", n_w)
        promp.noise_cov_ = r.covariance("noise_cov", n_dofs)
        promp.times_, promp.duration_, promp.n_steps_ = times, duration, len(times)
        return promp
