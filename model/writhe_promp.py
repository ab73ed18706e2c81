"""Writhe-augmented ProMP: one Gaussian over [w; s; omega] (Eq. (22)) and its sampling modes.

``fit`` learns a ProMP (Eqs. (1)-(3), constrained to rest where the demos rest), the mean
decontextualized trajectory Y* (Eqs. (13)-(16), Sect. 3.1), its writhe segments (Sect. 3.2),
every demo's chunk writhe (Sect. 3.3), the writhe w the model conditions on (its leading
directions given the context, :mod:`model.writhe_basis`) and the joint Gaussian of Eq. (22)
(:mod:`model.writhe_joint`).

The writhe of a trajectory is that of its *decontextualized* version z = y - Psi Sigma_ws
Sigma_s^-1 (s - mu_s) (Eq. (16)): the segments are found on the decontextualized mean, and the
raw demonstrations lie wherever their context put them (the feeding scoop moves with the plate by
up to 8 cm, past a segment through the mean scoop), which made their GLI jump with the context;
a trajectory conditioned on a writhe then did not have it (docs/design.md, "Writhe width"). The
raw demos are resampled to the common phase grid first.

Sampling modes and perturbations: :mod:`model.writhe_sampling`; the writhe of any trajectory:
:mod:`model.writhe_measure`; the fitted state and its files: :mod:`model.writhe_state`. Planar
(2-D) demos get z = 0 for the writhe; every trajectory returned keeps the demos' dimension.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import ArrayLike
from sklearn.base import BaseEstimator

from ._validation import as_demos, as_finite_array, as_positive_int, as_seed
from .errors import InsufficientDataError, InvalidInputError, NotFittedError
from .gaussian import Gaussian, context_gain
from .promp import ProMP
from .segments import find_segments
from .writhe_basis import DEFAULT_SHARE, WritheBasis, default_writhe_dim
from .writhe_joint import WritheJoint
from .writhe_measure import WritheMeasure
from .writhe_sampling import MODES, WritheSampler, WritheSamples
from .writhe_state import WritheState

__all__ = ["MODES", "WritheSamples", "WritheProMP"]

logger = logging.getLogger(__name__)

# Below this total turning (rad) the mean trajectory curls around nothing.
_STRAIGHT_TURNING = 1e-3


class WritheProMP(WritheSampler, WritheMeasure, WritheState, BaseEstimator):
    """ProMP augmented with the writhe of its trajectories (Sects. 3-4, Eq. (22)).

    Parameters
    ----------
    n_basis : int, default 20
        RBFs per DoF of the ProMP.
    n_chunks : int, optional
        Chunks M_sub per trajectory for the chunk writhe (Algorithm 3); None: 2 N_W, the
        paper's minimum.
    writhe_dim : int, optional
        Dimension d_w of the writhe the model conditions on (leading directions of the chunk
        writhe given the context, :mod:`model.writhe_basis`); None: at most
        max(1, floor(N / 2) - d_s) for N demos and d_s context columns, so that
        d_w + d_s <= N / 2, and no more than carry 99 % of the writhe's variance left by the
        context (docs/design.md, "Writhe width"). Capped at the chunk-writhe dimension and
        N - 1.
    n_levels : int, default 100
        Filtration levels (Sect. 3.2).
    margin : int, default 3
        Minimum samples between a cut and either end.
    tolerance : float, default 0.08
        Segment discovery's stopping rule (:func:`model.segments.find_segments`).
    ridge, cov_regularization : float
        ProMP weight-fit ridge (see :class:`~model.promp.ProMP`) and weight-covariance
        jitter (m^2).
    regularization : float, default 1e-6
        lambda_ws, relative jitter of the standardized w and s blocks (:mod:`model.writhe_joint`).
    rest : str, default "auto"
        Ends the plans start/end at rest at (:data:`model.rest.REST_MODES`; "auto": where the
        demos rest, "none": off).
    rest_order : int, default 2
        1: zero velocity; 2: zero velocity and acceleration at those ends.
    random_state : int, numpy.random.Generator or None
        Seeds what ``fit`` draws (the k-means restarts of Sect. 3.2; one draw from a
        Generator). None: fresh entropy, as in scikit-learn; the segments do not depend on it
        (tested). Sampling takes its own ``rng``.

    Attributes
    ----------
    promp_ : ProMP
    segments_ : ndarray, shape (n_segments, 2, 3)
    n_chunks_ : int
    discovery_ : SegmentDiscovery or None
        Diagnostics of Sect. 3.2 (None after :meth:`load`).
    mean_weights_ : ndarray, shape (n_w,)
        Mean decontextualized weights (the weights of Y*).
    chunk_writhe_ : ndarray, shape (n_demos, n_chunks_ * n_segments)
        Algorithm 3's writhe of every demo.
    writhe_basis_ : WritheBasis
        Maps chunk writhe to the model's writhe.
    writhe_ : ndarray, shape (n_demos, writhe_dim_)
        The model's writhe of every demo.
    writhe_dim_ : int
    writhe_explained_ : float
        Fraction of the variance of the positions given the context (through the weights)
        that the writhe explains: 1 - tr Sigma_{y|w,s} / tr Sigma_{y|s}, averaged over the
        time grid (:meth:`model.writhe_joint.WritheJoint.writhe_explained`).
    contexts_ : ndarray, shape (n_demos, n_context) or None
    joint_ : WritheJoint
        The Gaussian of Eq. (22) over [w; s; omega].
    context_gain_ : ndarray, shape (n_w, n_context) or None
        Sigma_ws Sigma_s^-1 of Eq. (14), with ``context_mean_`` mu_s (n_context,): they
        decontextualize trajectories before their writhe is computed (Eq. (16)).
    """

    def __init__(
        self,
        n_basis: int = 20,
        *,
        n_chunks: int | None = None,
        writhe_dim: int | None = None,
        n_levels: int = 100,
        margin: int = 3,
        tolerance: float = 0.08,
        ridge: float = 1e-6,
        cov_regularization: float = 1e-6,
        regularization: float = 1e-6,
        rest: str = "auto",
        rest_order: int = 2,
        random_state: int | np.random.Generator | None = None,
    ):
        self.n_basis = n_basis
        self.n_chunks = n_chunks
        self.writhe_dim = writhe_dim
        self.n_levels = n_levels
        self.margin = margin
        self.tolerance = tolerance
        self.ridge = ridge
        self.cov_regularization = cov_regularization
        self.regularization = regularization
        self.rest = rest
        self.rest_order = rest_order
        self.random_state = random_state

    # --------------------------------------------------------------------- fit
    def fit(
        self,
        demos: ArrayLike | list,
        contexts: ArrayLike | None = None,
        times: ArrayLike | list | None = None,
    ) -> WritheProMP:
        """Learn the ProMP, the segments, the demos' writhe and the joint Gaussian (Eq. (22)).

        Parameters
        ----------
        demos : array_like (n_demos, n_steps, n_dofs) or list of (n_steps_i, n_dofs)
            Demonstrated positions (m), n_dofs 2 (planar, z = 0 for the writhe) or 3.
        contexts : array_like, shape (n_demos, n_context) or (n_demos,), optional
            Context s of each demo; columns must vary and not be collinear.
        times : optional
            Sample times (s), as in :meth:`model.promp.ProMP.fit`.

        Returns
        -------
        WritheProMP
            self, fitted.
        """
        seed = as_seed(self.random_state)
        ts, ys = as_demos(demos, times)
        n, n_dofs = len(ys), ys[0].shape[1]
        if n_dofs not in (2, 3):
            raise InvalidInputError(f"demos must be 2-D or 3-D positions, got {n_dofs} DoFs")
        if n < 3:
            raise InsufficientDataError(f"fitting needs >= 3 demos, got {n}")
        s = self._check_contexts(contexts, n)
        promp = ProMP(self.n_basis, ridge=self.ridge, cov_regularization=self.cov_regularization,
                      rest=self.rest, rest_order=self.rest_order).fit(ys, ts)
        # Sect. 3.1: Y* is the mean decontextualized trajectory (the mean of the demos' weights).
        # context_gain raises on constant or collinear context columns.
        gain, s_mean = (None, None) if s is None else context_gain(promp.weights_, s)
        nu = promp.weights_ if s is None else promp.weights_ - (s - s_mean) @ gain.T
        mean_w = nu.mean(axis=0)
        pos = promp.trajectory(mean_w)[0]
        disc = find_segments(pos, promp.curvature(weights=mean_w), random_state=seed,
                             n_levels=self.n_levels, margin=self.margin, tolerance=self.tolerance,
                             demos=promp.trajectory(nu)[0])
        if disc.total_turning < _STRAIGHT_TURNING:
            raise InvalidInputError(
                f"the mean trajectory is straight (total turning {disc.total_turning:.2g} rad): "
                "it curls around nothing, so its writhe is undefined; use a plain ProMP"
            )
        n_seg = len(disc.segments)
        n_chunks = 2 * n_seg if self.n_chunks is None else as_positive_int(self.n_chunks,
                                                                          "n_chunks")
        phase = promp.times_ / promp.times_[-1]
        raw = np.stack([
            np.column_stack([np.interp(phase, t / t[-1], y[:, d]) for d in range(n_dofs)])
            for t, y in zip(ts, ys, strict=True)
        ])
        self.promp_, self.discovery_, self.mean_weights_ = promp, disc, mean_w
        self.segments_, self.n_chunks_, self.contexts_ = disc.segments, n_chunks, s
        self.context_gain_, self.context_mean_ = gain, s_mean
        chunks = self._chunk_writhe(raw, s)
        d_s = 0 if s is None else s.shape[1]
        share = DEFAULT_SHARE if self.writhe_dim is None else None
        basis = WritheBasis.fit(chunks, s, self._writhe_dim(n, d_s), share)
        self.chunk_writhe_, self.writhe_basis_ = chunks, basis
        self.writhe_ = basis.transform(chunks)
        self.writhe_dim_ = basis.dim
        self.joint_ = WritheJoint.fit(self.writhe_, s, promp.weights_, self.regularization,
                                      self.cov_regularization, promp.weight_projector())
        self.writhe_explained_ = self.joint_.writhe_explained(promp.design(None))
        return self

    def _writhe_dim(self, n: int, d_s: int) -> int:
        """The writhe dimension to fit; warns when it makes conditioning degenerate."""
        if self.writhe_dim is None:
            d_w = default_writhe_dim(n, d_s)
            if d_w + d_s >= n - 1:
                logger.warning(
                    "%d demos for %d context dimensions: even a 1-D writhe makes [w; s] "
                    "rank-deficient (d_w + d_s >= N - 1), so conditioning on it is set by "
                    "regularization=%g; record more demonstrations", n, d_s, self.regularization,
                )
            return d_w
        d_w = as_positive_int(self.writhe_dim, "writhe_dim")
        if d_w + d_s >= n - 1:
            logger.warning(
                "writhe_dim=%d with %d context dimensions and %d demos: [w; s] is "
                "rank-deficient (d_w + d_s >= N - 1), so conditioning on the writhe pins the "
                "weights and is set by regularization=%g; use writhe_dim <= %d (or None)",
                d_w, d_s, n, self.regularization, max(1, n // 2 - d_s),
            )
        return d_w

    def _check_contexts(self, contexts, n: int) -> np.ndarray | None:
        if contexts is None:
            return None
        s = as_finite_array(contexts, "contexts", ndim=(1, 2))
        s = s[:, None] if s.ndim == 1 else s
        if len(s) != n:
            raise InvalidInputError(f"contexts has {len(s)} rows but there are {n} demos")
        if n < s.shape[1] + 2:
            raise InsufficientDataError(
                f"{s.shape[1]} context columns need >= {s.shape[1] + 2} demos, got {n}"
            )
        return s

    def _check_fitted(self) -> None:
        if not hasattr(self, "joint_"):
            raise NotFittedError("this WritheProMP is not fitted yet; call fit(demos) first")

    def writhe_distribution(self, context: ArrayLike | None = None) -> Gaussian:
        """p(w | s), or p(w) without context, in writhe units (Eq. (12))."""
        self._check_fitted()
        return self.joint_.writhe_distribution(context)

    def conditional(
        self, context: ArrayLike | None = None, writhe: ArrayLike | None = None
    ) -> Gaussian:
        """p(omega | s, w) for one context and/or writhe vector (Eq. (12)); p(omega) if neither."""
        self._check_fitted()
        return self.joint_.weights_distribution(context, writhe)

    def trajectory(
        self, weights: ArrayLike, times: ArrayLike | None = None, duration: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations of ProMP weights (Eq. (1)); see ProMP."""
        self._check_fitted()
        return self.promp_.trajectory(weights, times, duration)
