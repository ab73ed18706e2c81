"""Episodic Relative Entropy Policy Search (Peters et al. 2010), as used in Sect. 4 (Fig. 16).

One update takes the rewards of a batch of sampled parameter vectors, finds the temperature
``eta`` that keeps the new sample weighting within a KL bound ``epsilon`` of the uniform one, and
refits the Gaussian search distribution by weighted maximum likelihood.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from model.errors import InsufficientDataError, InvalidInputError

_ETA_MIN = 1e-10


@dataclass(frozen=True)
class REPSUpdate:
    """The outcome of one REPS update.

    Attributes
    ----------
    eta : float
        Temperature at the optimum of the dual.
    weights : ndarray, shape (n_samples,)
        Normalized sample weights ``d_i``, summing to one.
    kl : float
        ``KL(d || uniform)`` in nats; equals ``epsilon`` when the bound is active.
    mean : ndarray, shape (dim,)
        Weighted mean of the samples.
    cov : ndarray, shape (dim, dim)
        Weighted covariance of the samples plus ``regularization * I``.
    """

    eta: float
    weights: np.ndarray
    kl: float
    mean: np.ndarray
    cov: np.ndarray


def reps_dual(eta: float, rewards: np.ndarray, epsilon: float) -> tuple[float, float]:
    """Dual function of episodic REPS and its derivative in ``eta``.

    ``g(eta) = eta * epsilon + eta * log(mean_i exp((R_i - max R) / eta))``; the constant
    ``max R`` is dropped, which moves neither the minimizer nor the gradient.

    Parameters
    ----------
    eta : float
        Temperature, > 0.
    rewards : ndarray, shape (n_samples,)
    epsilon : float
        KL bound in nats.

    Returns
    -------
    value, gradient : float
    """
    a = (rewards - rewards.max()) / eta
    # a <= 0 with max(a) = 0: the sum is in [1, n], so no shift is needed against overflow or
    # underflow (and scipy's logsumexp costs ~0.3 ms per call here, the whole update's budget).
    e = np.exp(a)
    total = e.sum()
    log_z = np.log(total / a.size)
    d = e / total
    value = eta * epsilon + eta * log_z
    gradient = epsilon + log_z - float(d @ a)
    return float(value), float(gradient)


def reps_weights(rewards: np.ndarray, epsilon: float) -> tuple[float, np.ndarray]:
    """Minimize the REPS dual over ``eta > 0`` (L-BFGS-B, analytic gradient).

    Parameters
    ----------
    rewards : array_like, shape (n_samples,)
    epsilon : float
        KL bound in nats, > 0.

    Returns
    -------
    eta : float
    weights : ndarray, shape (n_samples,)
        ``d_i proportional to exp((R_i - max R) / eta)``, normalized.
    """
    rewards = np.asarray(rewards, dtype=float)
    if rewards.ndim != 1 or rewards.size < 2:
        raise InsufficientDataError(
            f"REPS needs a 1-D array of at least 2 rewards, got shape {rewards.shape}"
        )
    if not np.all(np.isfinite(rewards)):
        raise InvalidInputError("REPS rewards contain NaN or inf; check the reward function")
    if not (np.isfinite(epsilon) and epsilon > 0):
        raise InvalidInputError(f"epsilon must be a positive KL bound in nats, got {epsilon}")
    spread = float(np.ptp(rewards))
    n = rewards.size
    if spread == 0.0:
        return np.inf, np.full(n, 1.0 / n)
    # Optimize log(eta): the dual is convex in eta but spans many decades of it.
    def fun(log_eta: np.ndarray) -> tuple[float, np.ndarray]:
        eta = float(np.exp(log_eta[0]))
        value, grad = reps_dual(eta, rewards, epsilon)
        return value, np.array([grad * eta])

    result = minimize(
        fun,
        x0=np.array([np.log(spread)]),
        jac=True,
        method="L-BFGS-B",
        bounds=[(np.log(_ETA_MIN * spread), np.log(1e6 * spread))],
        options={"ftol": 1e-14, "gtol": 1e-12, "maxiter": 500},
    )
    eta = float(np.exp(result.x[0]))
    weights = np.exp((rewards - rewards.max()) / eta)
    return eta, weights / weights.sum()


def reps_update(
    samples: np.ndarray,
    rewards: np.ndarray,
    epsilon: float = 0.5,
    regularization: float = 1e-6,
) -> REPSUpdate:
    """One episodic REPS step: sample weights, then weighted ML of a Gaussian.

    Parameters
    ----------
    samples : array_like, shape (n_samples, dim)
        Parameter vectors that were executed.
    rewards : array_like, shape (n_samples,)
        Their returns (higher is better).
    epsilon : float
        KL bound between successive sample weightings, nats.
    regularization : float
        Added to the covariance diagonal: ``n_samples`` samples give rank at most
        ``n_samples - 1``, so without it the next distribution would be degenerate.

    Returns
    -------
    REPSUpdate
    """
    samples = np.asarray(samples, dtype=float)
    rewards = np.asarray(rewards, dtype=float)
    if samples.ndim != 2 or samples.shape[0] != rewards.shape[0]:
        raise InvalidInputError(
            f"samples must be (n_samples, dim) matching rewards {rewards.shape}, "
            f"got {samples.shape}"
        )
    if not np.all(np.isfinite(samples)):
        raise InvalidInputError("REPS samples contain NaN or inf")
    if regularization < 0:
        raise InvalidInputError(f"regularization must be >= 0, got {regularization}")
    eta, d = reps_weights(rewards, epsilon)
    mean = d @ samples
    centred = samples - mean
    # Unbiased weighted covariance: the reliability-weights correction 1 / (1 - sum d_i^2).
    denom = max(1.0 - float(d @ d), 1e-12)
    cov = (centred.T * d) @ centred / denom
    cov = 0.5 * (cov + cov.T) + regularization * np.eye(samples.shape[1])
    kl = float(np.sum(d * np.log(np.maximum(d * d.size, 1e-300))))
    return REPSUpdate(eta=eta, weights=d, kl=kl, mean=mean, cov=cov)
