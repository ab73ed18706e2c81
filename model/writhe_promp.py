"""Writhe-augmented ProMP: one Gaussian over [w; s; omega] (Eq. (22)) and its sampling modes.

``fit`` learns a ProMP (Eqs. (1)-(3)), the mean decontextualized trajectory Y* (Eqs. (13)-(16),
Sect. 3.1), its writhe segments (Sect. 3.2), every demo's writhe vector w (Sect. 3.3, on the raw
demos resampled to the common phase grid) and the joint Gaussian of Eq. (22).

The joint Gaussian and its regularization: :mod:`model.writhe_joint`. With fewer demos than
writhe + context dimensions plus two, conditioning on [w; s] is set by the regularizer rather
than the data, and ``fit`` logs a warning saying so.

Sampling modes and perturbations: :mod:`model.writhe_sampling`. Planar (2-D) demos get z = 0
for the writhe; every trajectory returned keeps the demos' dimension.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from sklearn.base import BaseEstimator

from ._validation import as_demos, as_finite_array, as_positive_int, check_rng
from .errors import InsufficientDataError, InvalidInputError, NotFittedError
from .gaussian import Gaussian, decontextualize
from .promp import ProMP
from .segments import find_segments
from .writhe_joint import WritheJoint
from .writhe_sampling import MODES, WritheSampler, WritheSamples
from .writhe_vector import writhe_vectors

__all__ = ["MODES", "WritheSamples", "WritheProMP"]

logger = logging.getLogger(__name__)

# Below this total turning (rad) the mean trajectory curls around nothing.
_STRAIGHT_TURNING = 1e-3


class WritheProMP(WritheSampler, BaseEstimator):
    """ProMP augmented with the writhe of its trajectories (Sects. 3-4, Eq. (22)).

    Parameters
    ----------
    n_basis : int, default 20
        RBFs per DoF of the ProMP.
    n_chunks : int, optional
        Chunks M_sub per trajectory for the writhe vector; None: 2 N_W, the paper's minimum
        (fewest writhe dimensions per demo). A smaller value is raised to 2 N_W (logged).
    n_levels : int, default 100
        Filtration levels (Sect. 3.2).
    margin : int, default 3
        Minimum samples between a cut and either end.
    clip_percentile : float, default 95
        Radius of curvature clipped at this percentile (Eqs. (4)-(5)).
    ridge, cov_regularization : float
        ProMP weight-fit ridge (see :class:`~model.promp.ProMP`) and weight-covariance
        jitter (m^2).
    regularization : float, default 1e-6
        lambda_ws, relative jitter of the standardized w and s blocks (:mod:`model.writhe_joint`).

    Attributes
    ----------
    promp_ : ProMP
    segments_ : ndarray, shape (n_segments, 2, 3)
    n_chunks_ : int
    discovery_ : SegmentDiscovery or None
        Diagnostics of Sect. 3.2 (None after :meth:`load`).
    mean_weights_ : ndarray, shape (n_w,)
        Mean decontextualized weights (the weights of Y*).
    writhe_ : ndarray, shape (n_demos, n_chunks_ * n_segments)
    contexts_ : ndarray, shape (n_demos, n_context) or None
    joint_ : WritheJoint
        The Gaussian of Eq. (22) over [w; s; omega].
    """

    def __init__(
        self,
        n_basis: int = 20,
        n_chunks: int | None = None,
        n_levels: int = 100,
        margin: int = 3,
        clip_percentile: float = 95.0,
        ridge: float = 1e-6,
        cov_regularization: float = 1e-6,
        regularization: float = 1e-6,
    ):
        self.n_basis = n_basis
        self.n_chunks = n_chunks
        self.n_levels = n_levels
        self.margin = margin
        self.clip_percentile = clip_percentile
        self.ridge = ridge
        self.cov_regularization = cov_regularization
        self.regularization = regularization

    # --------------------------------------------------------------------- fit
    def fit(
        self,
        demos: ArrayLike | list,
        contexts: ArrayLike | None = None,
        times: ArrayLike | list | None = None,
        rng: np.random.Generator | None = None,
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
        rng : numpy.random.Generator, optional
            Seeds the k-means of Sect. 3.2; None uses ``default_rng(0)``.

        Returns
        -------
        WritheProMP
            self, fitted.
        """
        rng = np.random.default_rng(0) if rng is None else check_rng(rng)
        ts, ys = as_demos(demos, times)
        n, n_dofs = len(ys), ys[0].shape[1]
        if n_dofs not in (2, 3):
            raise InvalidInputError(f"demos must be 2-D or 3-D positions, got {n_dofs} DoFs")
        if n < 3:
            raise InsufficientDataError(f"fitting needs >= 3 demos, got {n}")
        s = self._check_contexts(contexts, n)
        promp = ProMP(self.n_basis, self.ridge, self.cov_regularization).fit(ys, ts)
        # Sect. 3.1: Y* is the mean decontextualized trajectory (equal to the ProMP mean).
        # decontextualize raises on constant or collinear context columns.
        nu = promp.weights_ if s is None else decontextualize(promp.weights_, s)
        mean_w = nu.mean(axis=0)
        pos = promp.trajectory(mean_w)[0]
        curv = promp.curvature(weights=mean_w, clip_percentile=self.clip_percentile)
        disc = find_segments(pos, curv, rng=rng, n_levels=self.n_levels, margin=self.margin)
        if disc.total_turning < _STRAIGHT_TURNING:
            raise InvalidInputError(
                f"the mean trajectory is straight (total turning {disc.total_turning:.2g} rad): "
                "it curls around nothing, so its writhe is undefined; use a plain ProMP"
            )
        n_min = 2 * len(disc.segments)
        n_chunks = n_min if self.n_chunks is None else as_positive_int(self.n_chunks, "n_chunks")
        if n_chunks < n_min:
            logger.warning(
                "n_chunks=%d < 2 x %d segments: raised to %d (Sect. 3.3 needs M >= 2 N_W)",
                n_chunks, len(disc.segments), n_min,
            )
            n_chunks = n_min
        phase = promp.times_ / promp.times_[-1]
        raw = np.stack([
            np.column_stack([np.interp(phase, t / t[-1], y[:, d]) for d in range(n_dofs)])
            for t, y in zip(ts, ys, strict=True)
        ])
        self.promp_, self.discovery_, self.mean_weights_ = promp, disc, mean_w
        self.segments_, self.n_chunks_, self.contexts_ = disc.segments, n_chunks, s
        self.writhe_ = writhe_vectors(raw, disc.segments, n_chunks)
        self._fit_joint(promp.weights_)
        return self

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

    def _fit_joint(self, weights: np.ndarray) -> None:
        d_a = self.writhe_.shape[1] + (0 if self.contexts_ is None else self.contexts_.shape[1])
        if d_a >= len(weights) - 1:
            logger.warning(
                "%d demos for %d writhe + context dimensions: Sigma_[w;s] is rank-deficient, "
                "so conditioning on them is a ridge regression set by regularization=%g; use "
                "fewer chunks or more demos", len(weights), d_a, self.regularization,
            )
        self.joint_ = WritheJoint.fit(
            self.writhe_, self.contexts_, weights, self.regularization, self.cov_regularization
        )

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

    def writhe_vectors(self, positions: ArrayLike) -> np.ndarray:
        """Writhe vectors of any trajectories against ``segments_`` (Algorithm 3).

        Parameters
        ----------
        positions : array_like, shape (n, n_steps, n_dofs) or (n_steps, n_dofs)

        Returns
        -------
        ndarray, shape (n, n_chunks_ * n_segments) or (n_chunks_ * n_segments,)
        """
        self._check_fitted()
        return writhe_vectors(positions, self.segments_, self.n_chunks_)

    def trajectory(
        self, weights: ArrayLike, times: ArrayLike | None = None, duration: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations of ProMP weights (Eq. (1)); see ProMP."""
        self._check_fitted()
        return self.promp_.trajectory(weights, times, duration)

    def save(self, path: str | Path) -> None:
        """Write the fitted model to ``path`` (.npz, no pickle); see :mod:`model.serialization`."""
        from .serialization import save_writhe_promp

        self._check_fitted()
        save_writhe_promp(self, path)

    @classmethod
    def load(cls, path: str | Path) -> WritheProMP:
        """Read a model written by :meth:`save`."""
        from .serialization import load_writhe_promp

        return load_writhe_promp(path)
