"""Normalized Gaussian radial basis functions over the phase z in [0, 1] (Phi_t of Eq. (1)).

b_i(z) = exp(-(z - c_i)^2 / (2 sigma^2)) with centres c_i = linspace(0, 1, n_basis), and
phi_i = b_i / sum_j b_j.

Default width: sigma = 2 * spacing, spacing = 1 / (n_basis - 1). Narrower normalized RBFs fit
positions well but ripple in the second derivative: with ``movement_primitives``' "overlap 0.7"
convention (sigma ~ 0.6 spacing, :meth:`RBFBasis.overlap_width`) a ProMP fitted to a circle
has a curvature that swings by +-30%, against ~0.2% at 2 spacings, and curvature, centres of
curvature and accelerations all come from these derivatives. Wider bases are worse conditioned;
the ridge term of the weight fit handles that.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_finite_array, as_positive_float, as_positive_int

__all__ = ["RBFBasis"]


class RBFBasis:
    """Normalized Gaussian RBFs and their first two derivatives with respect to the phase.

    Parameters
    ----------
    n_basis : int
        Number of basis functions (>= 1).
    width : float, optional
        Standard deviation sigma of each Gaussian in phase units; None for the default,
        2 / (n_basis - 1) (see the module docstring).
    """

    def __init__(self, n_basis: int = 20, width: float | None = None):
        self.n_basis = as_positive_int(n_basis, "n_basis")
        self.width = width
        if width is None:
            self.sigma = 2.0 / max(self.n_basis - 1, 1)
        else:
            self.sigma = as_positive_float(width, "width")
        self.centers = np.linspace(0.0, 1.0, self.n_basis)

    @staticmethod
    def overlap_width(n_basis: int, overlap: float = 0.7) -> float:
        """The width of ``movement_primitives``: sigma^2 = 1 / (8 n^2 ln(1 / overlap))."""
        return float(1.0 / (n_basis * np.sqrt(8.0 * np.log(1.0 / overlap))))

    def __repr__(self) -> str:
        return f"RBFBasis(n_basis={self.n_basis}, width={self.width!r})"

    def __call__(self, z: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate the basis at phases ``z``.

        Parameters
        ----------
        z : array_like, shape (n,)
            Phases (dimensionless), normally in [0, 1]; values outside extrapolate smoothly.

        Returns
        -------
        Phi, dPhi_dz, d2Phi_dz2 : numpy.ndarray, each shape (n, n_basis)
            The normalized basis and its first and second derivatives with respect to z
            (quotient rule on phi = b / S).
        """
        z = as_finite_array(z, "z", ndim=(0, 1)).reshape(-1)
        d = z[:, None] - self.centers
        inv_var = 1.0 / self.sigma**2
        expo = -0.5 * inv_var * d**2
        # Shifting by the row maximum leaves phi unchanged and keeps S >= 1 far outside [0, 1].
        b = np.exp(expo - expo.max(axis=1, keepdims=True))
        db = -inv_var * d * b
        d2b = (inv_var**2 * d**2 - inv_var) * b
        S = b.sum(axis=1, keepdims=True)
        dS = db.sum(axis=1, keepdims=True)
        d2S = d2b.sum(axis=1, keepdims=True)
        phi = b / S
        dphi = (db - phi * dS) / S
        d2phi = (d2b - 2.0 * dphi * dS - phi * d2S) / S
        return phi, dphi, d2phi
