"""Smoothness, reward and diversity of trajectories (Sect. 4, Eq. (23)).

- MSA, the mean squared acceleration: mean over time of ||yddot_t||^2 ((m/s^2)^2).
- Reward, Eq. (23): R = -min_t ||y_t - G|| - MSA / 50 (the paper mixes m and (m/s^2)^2).
- Diversity: the mean pairwise RMS distance between trajectories (m),
  ``mean_{i<j} sqrt(mean_t ||y_i(t) - y_j(t)||^2)``. It is in metres and falls to 0 when all
  samples coincide, so a smoothness gain can be weighed against the variety it costs. Its
  squared cousin has a closed form: the mean over pairs of the squared RMS distance equals twice
  the time average of the trace of the (unbiased) positional covariance
  (:func:`mean_positional_variance`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.distance import pdist

from ._validation import as_finite_array
from .errors import InsufficientDataError, InvalidInputError

__all__ = [
    "mean_squared_acceleration",
    "reward",
    "diversity",
    "mean_positional_variance",
]


def mean_squared_acceleration(accelerations: ArrayLike) -> np.ndarray | float:
    """MSA: mean over time of the squared acceleration norm (Sect. 4).

    Parameters
    ----------
    accelerations : array_like, shape (..., n_steps, n_dofs)
        Accelerations (m/s^2) of one or many trajectories on a time grid.

    Returns
    -------
    float or ndarray, shape (...)
        MSA ((m/s^2)^2) of each trajectory.
    """
    a = as_finite_array(accelerations, "accelerations", min_ndim=2)
    msa = np.mean(np.sum(a**2, axis=-1), axis=-1)
    return float(msa) if msa.ndim == 0 else msa


def reward(positions: ArrayLike, accelerations: ArrayLike, goal: ArrayLike) -> np.ndarray | float:
    """Reward of Eq. (23): ``R = -min_t ||y_t - G|| - MSA / 50``.

    Parameters
    ----------
    positions : array_like, shape (..., n_steps, n_dofs)
        Positions (m).
    accelerations : array_like, shape (..., n_steps, n_dofs)
        Accelerations (m/s^2) on the same grid.
    goal : array_like, shape (n_dofs,)
        Goal point G (m).

    Returns
    -------
    float or ndarray, shape (...)
        Reward of each trajectory.
    """
    y = as_finite_array(positions, "positions", min_ndim=2)
    a = as_finite_array(accelerations, "accelerations", min_ndim=2)
    g = as_finite_array(goal, "goal", ndim=1)
    if y.shape != a.shape:
        raise InvalidInputError(
            f"positions {y.shape} and accelerations {a.shape} must have the same shape"
        )
    if g.shape[0] != y.shape[-1]:
        raise InvalidInputError(f"goal has {g.shape[0]} coordinates, positions {y.shape[-1]}")
    distance = np.min(np.linalg.norm(y - g, axis=-1), axis=-1)
    r = -distance - np.mean(np.sum(a**2, axis=-1), axis=-1) / 50.0
    return float(r) if r.ndim == 0 else r


def _as_sample_set(positions) -> np.ndarray:
    y = as_finite_array(positions, "positions", ndim=3)
    if len(y) < 2:
        raise InsufficientDataError(f"diversity needs at least 2 trajectories, got {len(y)}")
    return y


def diversity(positions: ArrayLike) -> float:
    """Mean pairwise RMS distance between trajectories (m).

    Parameters
    ----------
    positions : array_like, shape (n_traj, n_steps, n_dofs)
        Trajectories (m) on a common time grid, n_traj >= 2.

    Returns
    -------
    float
        ``mean_{i<j} sqrt(mean_t ||y_i(t) - y_j(t)||^2)``.
    """
    y = _as_sample_set(positions)
    # Euclidean distance of the flattened trajectories / sqrt(n_steps) is the RMS distance.
    return float(np.mean(pdist(y.reshape(len(y), -1))) / np.sqrt(y.shape[1]))


def mean_positional_variance(positions: ArrayLike) -> float:
    """Time average of the trace of the positional covariance (m^2), unbiased (ddof = 1).

    Parameters
    ----------
    positions : array_like, shape (n_traj, n_steps, n_dofs)
        Trajectories (m) on a common time grid, n_traj >= 2.

    Returns
    -------
    float
        ``mean_t trace(cov_i(y_i(t)))``; half the mean pairwise squared RMS distance.
    """
    y = _as_sample_set(positions)
    return float(np.mean(np.sum(np.var(y, axis=0, ddof=1), axis=-1)))
