"""What the controller knows of the joints: ideal sensing, or noisy encoders and a Kalman filter.

Measurement model (docs/design.md, "Executor: measurement noise and the velocity estimate"):
each joint's encoder reads ``y_k = q_k + n_k`` with ``n_k ~ N(0, sigma^2)`` independent across
joints and ticks (``ExecutorSettings.measurement_noise_std``). A robot has no velocity sensor:
differencing the readings would give a velocity noise of ``sigma sqrt(2) / dt`` (4.2 rad/s at
``sigma`` = 3 mrad and 1 kHz), so the velocity, like the position the controller acts on, is
estimated by a steady-state Kalman filter per joint on the state ``x = [q, dq]``:

``x_k = F x_{k-1} + B u_{k-1} + B w``,  ``F = [[1, dt], [0, 1]]``,  ``B = [dt^2, dt]``

(the simulator's semi-implicit Euler step driven by the commanded acceleration ``u``), with
``w ~ N(0, sigma_a^2)`` the acceleration the model does not know
(``ExecutorSettings.estimator_accel_std``). The gain ``K`` comes from the discrete algebraic
Riccati equation (scipy); each tick predicts with ``u`` and corrects with the innovation:
``x^- = F x + B u``, ``x = x^- + K (y - q^-)``. Knowing ``u`` is what lets the filter be slow
against noise and still have no lag on the commanded motion.

With ``sigma = 0`` the sensing is ideal: the controller sees the simulator's joint state.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence

import numpy as np
import scipy.linalg

from executor.errors import SettingsError

# Noise draws are taken this many ticks at a time (one Generator call instead of one per
# tick; the sequence of draws is the same).
_BLOCK = 4096


class StateEstimator(abc.ABC):
    """The joint state the controller, the watchdog and the brake act on.

    :meth:`observe` gets the simulator's joint state after a step (ground truth) and the
    acceleration commanded for that step; it returns what the controller may know of the
    state. An estimator uses of the ground truth only what its sensors would read.
    """

    @abc.abstractmethod
    def reset(self, q: Sequence[float], dq: Sequence[float]) -> tuple[list[float], list[float]]:
        """Start from the arm at ``q`` (rad) moving at ``dq`` (rad/s); return the estimate."""

    @abc.abstractmethod
    def observe(self, q: Sequence[float], dq: Sequence[float], u: Sequence[float]
                ) -> tuple[list[float], list[float]]:
        """The estimate ``(q, dq)`` (rad, rad/s) after a step.

        Parameters
        ----------
        q, dq : sequence of float, shape (n,)
            The simulator's joint state after the step (rad, rad/s).
        u : sequence of float, shape (n,)
            The acceleration commanded for the step (rad/s^2).
        """


class IdealSensing(StateEstimator):
    """The controller sees the simulator's joint state exactly (no noise)."""

    def reset(self, q: Sequence[float], dq: Sequence[float]) -> tuple[list[float], list[float]]:
        return list(q), list(dq)

    def observe(self, q: Sequence[float], dq: Sequence[float], u: Sequence[float]
                ) -> tuple[list[float], list[float]]:
        return q, dq


def kalman_gain(noise_std: float, accel_std: float, dt: float) -> tuple[float, float]:
    """Steady-state gain ``(k_q, k_dq)`` of the filter in the module docstring.

    Parameters
    ----------
    noise_std : float
        Encoder noise (rad), > 0.
    accel_std : float
        Unmodelled acceleration (rad/s^2), > 0.
    dt : float
        Control period (s).

    Returns
    -------
    tuple of float
        Gains on the innovation (1, and 1/s), applied to the predicted state.
    """
    if not (noise_std > 0 and accel_std > 0 and dt > 0):
        raise SettingsError(f"the estimator needs noise_std, accel_std and dt > 0, got "
                            f"{noise_std}, {accel_std}, {dt}")
    F = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([[dt * dt], [dt]])
    H = np.array([[1.0, 0.0]])
    Q = accel_std**2 * (B @ B.T)
    R = np.array([[noise_std**2]])
    # The filter's Riccati equation is the control one of the dual system (F^T, H^T).
    P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    K = P @ H.T / (H @ P @ H.T + R)
    return float(K[0, 0]), float(K[1, 0])


class EncoderKalmanFilter(StateEstimator):
    """Noisy encoder readings and a steady-state Kalman filter per joint (module docstring).

    Parameters
    ----------
    noise_std : float
        Encoder noise standard deviation (rad), > 0.
    accel_std : float
        Standard deviation of the unmodelled acceleration (rad/s^2), > 0.
    dt : float
        Control period (s).
    rng : numpy.random.Generator
        Source of the encoder noise.
    n_joints : int

    Attributes
    ----------
    gain : tuple of float
        ``(k_q, k_dq)`` from :func:`kalman_gain`.
    last_reading : list of float
        The last encoder reading (rad).
    """

    def __init__(self, noise_std: float, accel_std: float, dt: float,
                 rng: np.random.Generator, n_joints: int = 7) -> None:
        self.noise_std, self.dt, self.n = float(noise_std), float(dt), int(n_joints)
        self.gain = kalman_gain(noise_std, accel_std, dt)
        self._rng = rng
        self._noise: list[list[float]] = []
        self._q = [0.0] * self.n
        self._dq = [0.0] * self.n
        self.last_reading = [0.0] * self.n

    def _read(self, q: Sequence[float]) -> list[float]:
        if not self._noise:
            block = self._rng.normal(0.0, self.noise_std, (_BLOCK, self.n))
            self._noise = block.tolist()[::-1]  # popped from the end, in draw order
        noise = self._noise.pop()
        self.last_reading = reading = [a + b for a, b in zip(q, noise, strict=True)]
        return reading

    def reset(self, q: Sequence[float], dq: Sequence[float]) -> tuple[list[float], list[float]]:
        """Start from the first reading at rest (a robot switched on holds still)."""
        self._q = self._read(q)
        self._dq = [0.0] * self.n
        return self._q, self._dq

    def observe(self, q: Sequence[float], dq: Sequence[float], u: Sequence[float]
                ) -> tuple[list[float], list[float]]:
        y = self._read(q)
        dt = self.dt
        kq, kv = self.gain
        q_est, dq_est = [], []
        for qj, vj, uj, yj in zip(self._q, self._dq, u, y, strict=True):
            v_pred = vj + uj * dt
            q_pred = qj + v_pred * dt
            r = yj - q_pred
            q_est.append(q_pred + kq * r)
            dq_est.append(v_pred + kv * r)
        self._q, self._dq = q_est, dq_est
        return q_est, dq_est


def make_estimator(noise_std: float, accel_std: float, dt: float,
                   rng: np.random.Generator, n_joints: int = 7) -> StateEstimator:
    """:class:`IdealSensing` for ``noise_std == 0``, else :class:`EncoderKalmanFilter`."""
    if noise_std == 0:
        return IdealSensing()
    return EncoderKalmanFilter(noise_std, accel_std, dt, rng, n_joints)


__all__ = ["EncoderKalmanFilter", "IdealSensing", "StateEstimator", "kalman_gain",
           "make_estimator"]
