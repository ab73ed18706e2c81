"""The TCP pose and Jacobian at one configuration, as passed from the model to tasks and limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Kinematics:
    """TCP pose and Jacobian at one configuration (buffers reused from tick to tick).

    Attributes
    ----------
    q : numpy.ndarray, shape (7,)
        Joint configuration (rad).
    position : numpy.ndarray, shape (3,)
        TCP position in the base frame (m).
    rotation : numpy.ndarray, shape (3, 3)
        TCP orientation in the base frame.
    jacobian : numpy.ndarray, shape (6, 7)
        TCP Jacobian, LOCAL_WORLD_ALIGNED: rows ``[v (m/s); omega (rad/s)]`` per rad/s.
    """

    q: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    jacobian: np.ndarray
