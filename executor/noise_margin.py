"""How far the observer's noise can push the arm past its command: the margin of the clip.

With encoder noise the disturbance observer (:mod:`executor.disturbance`) estimates the
deficit from the Kalman filter's velocity (:mod:`executor.sensing`), and the filter's velocity
moves by ``k_dq r_k`` on every tick beyond the acceleration it predicted (``r_k`` its
innovation). The observer reads that as a deficit: on an arm that does exactly what is sent,

``w~_k = c_{k-1-D} - (dq^_k - dq^_{k-1}) / dt = -k_dq r_k / dt``    (plus the true deficit)

and its low-pass ``z`` carries a noise ``z - w`` that the torque sends to the arm *outside* the
acceleration clip. Per joint, with the estimation error ``e = x^ - x`` after the update, the
noise-driven part is the linear system driven by the encoder noise ``n_k ~ N(0, sigma^2)``::

    r_k = n_k - H F e_{k-1}
    e_k = F e_{k-1} + K r_k
    z_k = (1 - beta) z_{k-1} - beta k_dq / dt r_k          beta = dt / (T + dt)

i.e. ``s_k = A s_{k-1} + b n_k`` on ``s = [e_q, e_dq, z]``, whose stationary covariance solves
the discrete Lyapunov equation ``S = A S A^T + sigma^2 b b^T``. :func:`observer_noise_std`
gives ``sqrt(S_zz)`` (rad/s^2) and the std of the per-tick change ``z_k - z_{k-1}``; the joint
control narrows its acceleration box by :data:`MARGIN_SIGMAS` times the first and its jerk box
by as many times the second over ``dt`` (:func:`noise_margins`; docs/design.md, "Executor:
gains for the realistic plant", "With encoder noise"). Without noise both are exactly 0: the
boxes, and every noise-free run, are unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from executor.errors import SettingsError
from executor.sensing import deficit_transition

#: Multiple ``k`` of the noise stds the acceleration and jerk boxes are narrowed by. Bounded
#: above by the brake: the boxes must keep the planned stop's 0.8 of the limits
#: (:data:`executor.brake.BRAKE_FRACTION`) within reach on every joint at the largest noise of
#: the tests, 3 mrad (std of ``z`` 0.395 rad/s^2; joint 2 kept at 7.35 rad/s^2: k <= 3.4). At
#: 3 a Gaussian exceeds k std with probability 1.35e-3 on the side the command is cut at, and
#: only the ticks the command sits at its bound count; measured, docs/design.md.
MARGIN_SIGMAS = 3.0


def observer_noise_std(noise_std: float, gain: tuple[float, ...], time_constant: float,
                       dt: float) -> tuple[float, float]:
    """Stationary std of the observer's output on pure encoder noise (module docstring).

    Parameters
    ----------
    noise_std : float
        Encoder noise ``sigma`` (rad), >= 0.
    gain : tuple of float
        The Kalman filter's ``(k_q, k_dq)`` (1, 1/s).
    time_constant : float
        The observer's ``T`` (s), >= 0.
    dt : float
        Control period (s), > 0.

    Returns
    -------
    tuple of float
        ``(std of z, std of z_k - z_{k-1})`` in rad/s^2; ``(0, 0)`` for ``noise_std == 0``.

    Raises
    ------
    SettingsError
        On a negative noise or time constant, a non-positive period, or gains for which the
        filter's error dynamics are not stable (no stationary covariance).
    """
    if not (noise_std >= 0 and time_constant >= 0 and dt > 0):
        raise SettingsError(f"need noise_std >= 0, time_constant >= 0 and dt > 0, got "
                            f"{noise_std}, {time_constant}, {dt}")
    if noise_std == 0:
        return 0.0, 0.0
    if len(gain) == 3:
        return _deficit_filter_noise_std(noise_std, gain, time_constant, dt)
    kq, kv = (float(g) for g in gain)
    beta = dt / (time_constant + dt)
    F = np.array([[1.0, dt], [0.0, 1.0]])
    K = np.array([[kq], [kv]])
    HF = F[:1, :]                                   # H F, H = [1, 0]
    g = beta * kv / dt
    A = np.zeros((3, 3))
    A[:2, :2] = F - K @ HF
    A[2, :2] = g * HF[0]
    A[2, 2] = 1.0 - beta
    b = np.array([kq, kv, -g])
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise SettingsError(f"the filter's gains {gain} leave its error dynamics unstable")
    S = _stationary_covariance(A, noise_std**2 * np.outer(b, b))
    # z_k - z_{k-1} = (A - I)[2] s_{k-1} + b[2] n_k
    d = A[2] - np.array([0.0, 0.0, 1.0])
    rate_var = d @ S @ d + (noise_std * b[2]) ** 2
    return math.sqrt(S[2, 2]), math.sqrt(rate_var)


def _deficit_filter_noise_std(noise_std: float, gain: tuple[float, float, float],
                              time_constant: float, dt: float) -> tuple[float, float]:
    """:func:`observer_noise_std` for :class:`executor.sensing.DeficitKalmanFilter`, whose
    deficit the observer low-passes: on ``s = [e_q, e_dq, e_w, z]`` (errors after the update),
    ``e_k = (I - K H) F e_{k-1} + K n_k`` and ``z_k = (1 - beta) z_{k-1} + beta e_w,k``."""
    K = np.array([float(g) for g in gain])
    beta = dt / (time_constant + dt)
    F = deficit_transition(dt)
    H = np.array([1.0, 0.0, 0.0])
    E = (np.eye(3) - np.outer(K, H)) @ F
    A = np.zeros((4, 4))
    A[:3, :3] = E
    A[3, :3] = beta * E[2]
    A[3, 3] = 1.0 - beta
    b = np.append(K, beta * K[2])
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise SettingsError(f"the filter's gains {gain} leave its error dynamics unstable")
    S = _stationary_covariance(A, noise_std**2 * np.outer(b, b))
    d = A[3] - np.array([0.0, 0.0, 0.0, 1.0])
    rate_var = d @ S @ d + (noise_std * b[3]) ** 2
    return math.sqrt(S[3, 3]), math.sqrt(rate_var)


def estimate_noise_std(noise_std: float, gain: tuple[float, ...], dt: float
                       ) -> tuple[float, float]:
    """Stationary stds of the filter's position and velocity errors on pure encoder noise,
    ``(sqrt(S_qq) (rad), sqrt(S_dq,dq) (rad/s))`` of ``e_k = (I - K H) F e_{k-1} + K n_k``
    (errors after the update; ``F`` the constant-velocity model for a gain ``(k_q, k_dq)``,
    :func:`executor.sensing.deficit_transition` for :class:`executor.sensing.
    DeficitKalmanFilter`'s ``(k_q, k_dq, k_w)``; the linear filter: the friction law's slope in
    its prediction is not in it; docs/design.md, "The friction's jerk at rest").

    Raises
    ------
    SettingsError
        On a negative noise, a non-positive period, or unstable error dynamics.
    """
    if not (noise_std >= 0 and dt > 0):
        raise SettingsError(f"need noise_std >= 0 and dt > 0, got {noise_std}, {dt}")
    if noise_std == 0:
        return 0.0, 0.0
    K = np.array([float(g) for g in gain])
    F = deficit_transition(dt) if len(K) == 3 else np.array([[1.0, dt], [0.0, 1.0]])
    H = np.zeros(len(K))
    H[0] = 1.0
    E = (np.eye(len(K)) - np.outer(K, H)) @ F
    if np.max(np.abs(np.linalg.eigvals(E))) >= 1.0:
        raise SettingsError(f"the filter's gains {gain} leave its error dynamics unstable")
    S = _stationary_covariance(E, noise_std**2 * np.outer(K, K))
    return math.sqrt(S[0, 0]), math.sqrt(S[1, 1])


def velocity_noise_std(noise_std: float, gain: tuple[float, float, float], dt: float
                       ) -> float:
    """The velocity error's std of :func:`estimate_noise_std` (rad/s)."""
    return estimate_noise_std(noise_std, gain, dt)[1]


def estimator_noise_std(estimator, dt: float) -> tuple[float, float]:
    """:func:`estimate_noise_std` of a :class:`executor.sensing.StateEstimator` (its
    ``noise_std`` and ``gain``) over ``dt`` (s): ``(0, 0)`` for ideal sensing."""
    gain, noise = getattr(estimator, "gain", None), getattr(estimator, "noise_std", 0.0)
    if gain is None or noise == 0:
        return 0.0, 0.0
    return estimate_noise_std(noise, gain, dt)


def _stationary_covariance(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``S = sum_k A^k Q A^kT``, the solution of ``S = A S A^T + Q`` for a stable ``A``, by
    doubling (``S <- S + A S A^T``, ``A <- A^2``): no linear solve, which the states' scales
    (rad, rad/s, rad/s^2 over a 1 ms period) leave ill-conditioned."""
    S, P = Q.copy(), A.copy()
    for _ in range(64):
        step = P @ S @ P.T
        S = S + step
        P = P @ P
        if not np.any(np.abs(step) > 1e-16 * np.abs(S)):
            break
    return 0.5 * (S + S.T)


def noise_margins(noise_std: float, gain: tuple[float, float] | None, time_constant: float,
                  dt: float, sigmas: float = MARGIN_SIGMAS) -> tuple[float, float]:
    """What the acceleration and jerk boxes are narrowed by: ``sigmas`` times the stds of
    :func:`observer_noise_std`, the change per tick over ``dt`` for the jerk.

    Returns
    -------
    tuple of float
        ``(acceleration margin (rad/s^2), jerk margin (rad/s^3))``; ``(0, 0)`` without noise
        (``noise_std`` 0 or ``gain`` None: ideal sensing).
    """
    if noise_std == 0 or gain is None:
        return 0.0, 0.0
    std, rate_std = observer_noise_std(noise_std, gain, time_constant, dt)
    return sigmas * std, sigmas * rate_std / dt


__all__ = ["MARGIN_SIGMAS", "estimate_noise_std", "estimator_noise_std", "noise_margins",
           "observer_noise_std", "velocity_noise_std"]
