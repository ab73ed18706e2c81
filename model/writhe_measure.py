"""The writhe of any trajectories under a fitted writhe ProMP (Sect. 3.3, Algorithm 3, Eq. (16)).

A trajectory's writhe is that of its *decontextualized* version z = y - Psi Sigma_ws Sigma_s^-1
(s - mu_s) (Eq. (16)): the segments are found on the decontextualized mean, and raw trajectories
lie wherever their context put them, which made their GLI jump with the context
(docs/design.md, "Writhe width"). The chunk writhe (GLI of every chunk against every segment) is
mapped to the model's writhe by its :class:`~model.writhe_basis.WritheBasis`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array
from .errors import InvalidInputError
from .writhe_vector import chunk_writhe

__all__ = ["WritheMeasure"]


class WritheMeasure:
    """Writhe measurement of :class:`~model.writhe_promp.WritheProMP` (a mixin).

    Needs the fitted ``promp_``, ``segments_``, ``n_chunks_``, ``context_gain_``,
    ``context_mean_``, ``writhe_basis_`` and the method ``_check_fitted`` of the estimator.
    """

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
