"""Joint friction of the Panda as identified by Gaz et al., IEEE RA-L 2019.

The law, per joint ``i`` (their public repository marcocognetti/FrankaEmikaPandaDynModel,
``get_FrictionTorque.m``)::

    tau_f(qd) = A / (1 + exp(-alpha (qd + phi))) - A / (1 + exp(-alpha phi))     [N m]

with ``qd`` in rad/s: a smooth, saturating Coulomb-plus-viscous friction that is zero at rest
(the second term removes the offset at ``qd = 0``) and tends to ``A (1 - 1/(1+exp(-alpha phi)))``
at large speeds. It opposes motion: the joint feels ``tau_motor - tau_f(qd)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Identified parameters, joints 1..7 (Gaz et al. 2019, the repository above).
GAZ_A = (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489)
GAZ_PHI = (0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526)
GAZ_ALPHA = (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336)


class GazFriction:
    """The friction torque of the seven joints at a joint velocity.

    Parameters
    ----------
    scale : sequence of float, optional
        Per-joint factor on the amplitude ``A`` (``mismatch``); default 1.
    """

    def __init__(self, scale: Sequence[float] | None = None) -> None:
        scale = np.ones(7) if scale is None else np.asarray(scale, dtype=float)
        self.a = np.asarray(GAZ_A) * scale
        self.phi = np.asarray(GAZ_PHI)
        self.alpha = np.asarray(GAZ_ALPHA)
        self._offset = self.a / (1.0 + np.exp(-self.alpha * self.phi))
        self._a_list, self._phi_list = self.a.tolist(), self.phi.tolist()
        self._alpha_list, self._offset_list = self.alpha.tolist(), self._offset.tolist()

    def torque(self, dq: np.ndarray | Sequence[float]) -> np.ndarray:
        """Friction torque (N m) at joint velocities ``dq`` (rad/s), shape ``(7,)``."""
        dq = np.asarray(dq, dtype=float)
        return self.a / (1.0 + np.exp(-self.alpha * (dq + self.phi))) - self._offset

    def torque_list(self, dq: Sequence[float]) -> list[float]:
        """:meth:`torque` on a list, in plain Python (the 1 kHz loop's fast path; tested equal)."""
        return [a / (1.0 + math.exp(-al * (v + p))) - o
                for v, a, p, al, o in zip(dq, self._a_list, self._phi_list, self._alpha_list,
                                          self._offset_list, strict=True)]

    def per_joint(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """``(A, phi, alpha, offset)`` as lists of Python floats, offset ``A / (1 + exp(-alpha
        phi))`` (N m): the constants of :meth:`torque_list`, for a loop that fuses the law."""
        return (list(self._a_list), list(self._phi_list), list(self._alpha_list),
                list(self._offset_list))

    def describe(self) -> dict:
        """The law's parameters, JSON-friendly."""
        return {"law": "Gaz et al. RA-L 2019", "A_nm": self.a.tolist(),
                "phi_rad_s": self.phi.tolist(), "alpha_s_rad": self.alpha.tolist()}


__all__ = ["GAZ_A", "GAZ_ALPHA", "GAZ_PHI", "GazFriction"]
