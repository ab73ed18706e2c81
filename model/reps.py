"""Episodic Relative Entropy Policy Search (Peters et al. 2010), as used in Sect. 4 (Fig. 16).

One update takes the rewards of a batch of sampled parameter vectors, finds the temperature
``eta`` that keeps the new sample weighting within a KL bound ``epsilon`` of the uniform one, and
refits the Gaussian search distribution by weighted maximum likelihood. The parameter vectors can
be anything a Gaussian is searched over: ProMP weights, or [w; s] whose weights come from
p(omega | w, s) (:meth:`model.writhe_promp.WritheProMP.sample` in ``conditioned`` mode).

The temperature (docs/design.md, "REPS temperature"): the dual g(eta) is convex and
g'(eta) = epsilon - KL(d_eta || uniform), with KL decreasing in eta from log(N / #argmax R) (all
weight on the best samples) to 0. So the optimum is the root of KL(eta) = epsilon, found by a
bracketed scalar search (Brent) on log eta; when even the greedy limit keeps
KL <= epsilon the bound is inactive and the weights are uniform over the best samples. Either way
KL(d || uniform) <= epsilon, which a gradient search on log eta did not guarantee: L-BFGS-B
stopped at its lower bound where the dual is flat and put all the weight on one sample,
KL = log N > epsilon (seen with skewed rewards at epsilon >= 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from model.errors import InsufficientDataError, InvalidInputError

# The root of KL(eta) = epsilon is bracketed in log(eta / spread) within these decades.
_LOG_ETA_RANGE = (-60.0, 60.0)
# Relative accuracy of the root in eta: KL is met to far better than epsilon * 1e-3.
_XTOL = 1e-12


@dataclass(frozen=True)
class REPSUpdate:
    """The outcome of one REPS update.

    Attributes
    ----------
    eta : float
        Temperature at the optimum of the dual (0 in the greedy limit, inf for equal rewards).
    weights : ndarray, shape (n_samples,)
        Normalized sample weights ``d_i``, summing to one.
    kl : float
        ``KL(d || uniform)`` in nats; <= ``epsilon``, equal to it when the bound is active.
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


def _kl_of(a: np.ndarray) -> float:
    """KL(d || uniform) of d ~ exp(a), a = (R - max R) / eta <= 0, from log-weights (stable)."""
    lse = float(np.log(np.exp(a).sum()))
    logd = a - lse
    return float(np.sum(np.exp(logd) * (logd + np.log(a.size))))


def reps_weights(rewards: np.ndarray, epsilon: float) -> tuple[float, np.ndarray]:
    """The REPS temperature and sample weights, KL(d || uniform) <= epsilon guaranteed.

    Solves KL(d_eta || uniform) = epsilon for eta (the dual's stationarity condition, module
    docstring) by Brent's method on log eta within a bracket; when the bound cannot be active
    (epsilon >= log(N / #best)), returns eta = 0 and uniform weights on the best samples.

    Parameters
    ----------
    rewards : array_like, shape (n_samples,)
    epsilon : float
        KL bound in nats, > 0.

    Returns
    -------
    eta : float
        Temperature (0: the greedy limit; inf: all rewards equal).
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
    n = rewards.size
    gap = rewards - rewards.max()  # <= 0
    spread = float(-gap.min())
    if spread == 0.0:
        return np.inf, np.full(n, 1.0 / n)
    best = gap == 0.0
    if epsilon >= np.log(n / best.sum()):
        return 0.0, best / best.sum()

    def excess(log_eta: float) -> float:  # KL - epsilon, decreasing in log eta
        return _kl_of(gap / (spread * np.exp(log_eta))) - epsilon

    lo, hi = _LOG_ETA_RANGE
    if excess(lo) <= 0.0:  # KL already within the bound at the smallest temperature
        log_eta = lo
    elif excess(hi) >= 0.0:  # cannot happen for epsilon > 0 (KL -> 0), kept for safety
        log_eta = hi
    else:
        log_eta = brentq(excess, lo, hi, xtol=_XTOL, rtol=4 * np.finfo(float).eps)
        # Brent's root may sit a rounding step on the wrong side: step to the safe one.
        while excess(log_eta) > 0.0:
            log_eta += 1e-12 * max(1.0, abs(log_eta))
    eta = spread * float(np.exp(log_eta))
    a = gap / eta
    w = np.exp(a - a.max())
    return eta, w / w.sum()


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
        Parameter vectors that were executed (any dimension: weights, [w; s], ...).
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
    nz = d > 0
    kl = float(np.sum(d[nz] * np.log(d[nz] * d.size)))
    return REPSUpdate(eta=eta, weights=d, kl=kl, mean=mean, cov=cov)
