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

Sampling modes and perturbations: :mod:`model.writhe_sampling`. Planar (2-D) demos get z = 0
for the writhe; every trajectory returned keeps the demos' dimension.
"""

from __future__ import annotations

import logging
import numbers
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from sklearn.base import BaseEstimator

from ._validation import as_demos, as_finite_array, as_positive_int, as_seed
from .errors import InsufficientDataError, InvalidInputError, NotFittedError
from .gaussian import Gaussian, context_gain
from .promp import ProMP
from .rest import REST_MODES
from .segments import find_segments
from .serialization import read_model_file, write_model_file
from .state import StateReader
from .writhe_basis import DEFAULT_SHARE, WritheBasis, default_writhe_dim
from .writhe_joint import WritheJoint
from .writhe_sampling import MODES, WritheSampler, WritheSamples
from .writhe_vector import chunk_writhe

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

    def decontextualized(self, positions: ArrayLike, context: ArrayLike) -> np.ndarray:
        """Trajectories with the linear effect of their context removed, Eq. (16).

        z_t = y_t - Psi_t^T Sigma_ws Sigma_s^-1 (s - mu_s), with Psi_t on the model's phase grid
        when the trajectories have its ``n_steps_`` samples, else on a uniform phase grid.

        Parameters
        ----------
        positions : array_like, shape (n, n_steps, n_dofs) or (n_steps, n_dofs)
        context : array_like, shape (n_context,) (shared) or (n, n_context)

        Returns
        -------
        ndarray, shape of ``positions``
        """
        self._check_fitted()
        return self._remove_context(positions, context)

    def _remove_context(self, positions, context) -> np.ndarray:
        y = as_finite_array(positions, "positions", ndim=(2, 3), last=self.promp_.n_dofs_)
        if self.context_gain_ is None:
            raise InvalidInputError("the model was fitted without contexts; nothing to remove")
        single = y.ndim == 2
        y3 = y[None] if single else y
        s = as_finite_array(context, "context", ndim=(1, 2), last=len(self.context_mean_))
        s = np.broadcast_to(s, (len(y3), s.shape[-1])) if s.ndim == 1 else s
        if len(s) != len(y3):
            raise InvalidInputError(f"context has {len(s)} rows for {len(y3)} trajectories")
        n_steps = y3.shape[1]
        p = self.promp_
        phase = (p.times_ / p.times_[-1] if n_steps == p.n_steps_
                 else np.linspace(0.0, 1.0, n_steps))
        shift = p.trajectory((s - self.context_mean_) @ self.context_gain_.T,
                             times=phase * p.duration_)[0]
        z = y3 - shift
        return z[0] if single else z

    def _chunk_writhe(self, positions: np.ndarray, context) -> np.ndarray:
        if self.context_gain_ is not None:
            if context is None:
                raise InvalidInputError(
                    "the model was fitted with contexts: pass each trajectory's context, its "
                    "writhe is taken after removing the context's effect (Eq. (16))"
                )
            positions = self._remove_context(positions, context)
        elif context is not None:
            raise InvalidInputError("the model was fitted without contexts; pass context=None")
        cw = chunk_writhe(positions, self.segments_, self.n_chunks_)
        return cw.reshape(cw.shape[:-2] + (-1,))

    def chunk_writhe(self, positions: ArrayLike, context: ArrayLike | None = None) -> np.ndarray:
        """Algorithm 3's writhe of any trajectories against ``segments_``.

        Parameters
        ----------
        positions : array_like, shape (n, n_steps, n_dofs) or (n_steps, n_dofs)
            On the model's phase grid (chunks are cut by sample index).
        context : array_like, shape (n_context,) or (n, n_context); required with contexts
            The trajectories are decontextualized first (:meth:`decontextualized`).

        Returns
        -------
        ndarray, shape (n, n_chunks_ * n_segments) or (n_chunks_ * n_segments,)
            ``[..., chunk * n_segments + segment]``.
        """
        self._check_fitted()
        return self._chunk_writhe(positions, context)

    def writhe_vectors(self, positions: ArrayLike, context: ArrayLike | None = None
                       ) -> np.ndarray:
        """The model's writhe w of any trajectories (as ``writhe_``), see :meth:`chunk_writhe`.

        Returns
        -------
        ndarray, shape (n, writhe_dim_) or (writhe_dim_,)
        """
        return self.writhe_basis_.transform(self.chunk_writhe(positions, context))

    def trajectory(
        self, weights: ArrayLike, times: ArrayLike | None = None, duration: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations of ProMP weights (Eq. (1)); see ProMP."""
        self._check_fitted()
        return self.promp_.trajectory(weights, times, duration)

    # -------------------------------------------------------------- persistence
    def to_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """The fitted state: JSON-able ``meta`` and float ``arrays`` (see :meth:`from_state`).

        ``random_state`` is stored only if it is an int (a Generator has no JSON form; a loaded
        model never refits).
        """
        self._check_fitted()
        params = self.get_params()
        if not isinstance(params["random_state"], int | type(None)):
            params["random_state"] = None
        meta = {"params": params, "n_chunks": self.n_chunks_,
                "writhe_explained": self.writhe_explained_}
        arrays = {"segments": self.segments_, "mean_weights": self.mean_weights_,
                  "chunk_writhe": self.chunk_writhe_}
        if self.contexts_ is not None:
            arrays |= {"contexts": self.contexts_, "context_gain": self.context_gain_,
                       "context_mean": self.context_mean_}
        for name, part in (("promp", self.promp_), ("joint", self.joint_),
                           ("basis", self.writhe_basis_)):
            part_meta, part_arrays = part.to_state()
            meta[name] = part_meta
            arrays |= {f"{name}.{k}": v for k, v in part_arrays.items()}
        return meta, arrays

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray]) -> WritheProMP:
        """A fitted model from :meth:`to_state`'s output, every field checked.

        Raises
        ------
        InvalidInputError
            Naming the field that is missing, inconsistent or out of range.
        """
        r = StateReader(meta, arrays, "model")
        model = cls(**_params(r.value("params", dict)))
        parts = {}
        for name in ("promp", "joint", "basis"):
            prefix = f"{name}."
            parts[name] = (r.value(name, dict),
                           {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)})
        promp = ProMP.from_state(*parts["promp"])
        if promp.n_dofs_ not in (2, 3):
            raise r.fail(f"promp has {promp.n_dofs_} DoFs; a writhe model has 2 or 3")
        n_w, n_demos = len(promp.mean_), len(promp.weights_)
        segments = r.array("segments", (None, 2, 3))
        n_chunks = r.integer("n_chunks", 1, 100_000)
        chunks = r.array("chunk_writhe", (n_demos, n_chunks * len(segments)))
        basis = WritheBasis.from_state(*parts["basis"])
        if len(basis.mean) != chunks.shape[1]:
            raise r.fail(f"the writhe basis maps {len(basis.mean)} chunk-writhe components, "
                         f"the chunk writhe has {chunks.shape[1]}")
        joint = WritheJoint.from_state(*parts["joint"], n_w=n_w)
        if joint.d_w != basis.dim:
            raise r.fail(f"the joint holds a {joint.d_w}-D writhe, the basis gives {basis.dim}")
        contexts = gain = s_mean = None
        if joint.d_s:
            contexts = r.array("contexts", (n_demos, joint.d_s))
            gain = r.array("context_gain", (n_w, joint.d_s))
            s_mean = r.array("context_mean", (joint.d_s,))
        elif "contexts" in arrays:
            raise r.fail("contexts are stored but the joint has no context block")
        model.context_gain_, model.context_mean_ = gain, s_mean
        model.promp_, model.joint_, model.writhe_basis_ = promp, joint, basis
        model.discovery_ = None
        model.segments_, model.n_chunks_, model.contexts_ = segments, n_chunks, contexts
        model.mean_weights_ = r.array("mean_weights", (n_w,))
        model.chunk_writhe_ = chunks
        model.writhe_ = basis.transform(chunks)
        model.writhe_dim_ = basis.dim
        model.writhe_explained_ = r.number("writhe_explained", -1e-9, 1.0 + 1e-9)
        return model

    def save(self, path: str | Path) -> None:
        """Write the fitted model to ``path`` (.npz, no pickle; :mod:`model.serialization`)."""
        write_model_file(path, *self.to_state())

    @classmethod
    def load(cls, path: str | Path) -> WritheProMP:
        """Read a model written by :meth:`save`.

        Raises
        ------
        InvalidInputError
            If the file is empty, truncated, tampered or inconsistent (saying what is wrong).
        """
        return cls.from_state(*read_model_file(path))


def _params(params: dict) -> dict:
    """Constructor arguments from a file, each of a type and range the estimator accepts."""
    r = StateReader(params, {}, "model params")
    known = set(WritheProMP().get_params())
    unknown = set(params) - known
    if unknown:
        raise r.fail(f"unknown parameters {sorted(unknown)}")
    out = {
        "n_basis": r.integer("n_basis", 1, 10_000),
        "n_levels": r.integer("n_levels", 2, 100_000),
        "margin": r.integer("margin", 1, 100_000),
        "tolerance": r.number("tolerance", 0.0),
        "ridge": r.number("ridge", 0.0),
        "cov_regularization": r.number("cov_regularization", 0.0),
        "regularization": r.number("regularization", 0.0),
        "rest": r.choice("rest", REST_MODES),
        "rest_order": r.integer("rest_order", 1, 2),
    }
    for key in ("n_chunks", "writhe_dim", "random_state"):
        v = r.value(key, (int, type(None)))
        if isinstance(v, numbers.Integral) and v < 0:
            raise r.fail(f"{key!r} must be >= 0, got {v}")
        out[key] = v
    return out
