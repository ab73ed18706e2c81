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
On the realistic plant under noise the filter also carries the acceleration deficit
(:class:`DeficitKalmanFilter`, docs/design.md, "Executor: brake", "The noisy brake").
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


def deficit_kalman_gain(noise_std: float, accel_std: float, deficit_step_std: float,
                        dt: float) -> tuple[float, float, float]:
    """Steady-state gain ``(k_q, k_dq, k_w)`` of :class:`DeficitKalmanFilter`.

    The state ``[q, dq, w]`` with ``w`` the acceleration deficit (rad/s^2), a random walk of
    ``deficit_step_std`` per tick: ``F = [[1, dt, -dt^2], [0, 1, -dt], [0, 0, 1]]``, the input
    ``B = [dt^2, dt, 0]`` driven by the acting command and ``accel_std`` of unknown acceleration
    beyond ``w``. Gains on the innovation (1, 1/s, 1/s^2), applied to the predicted state.
    """
    if not (noise_std > 0 and accel_std > 0 and deficit_step_std > 0 and dt > 0):
        raise SettingsError(f"the estimator needs noise_std, accel_std, deficit_step_std and "
                            f"dt > 0, got {noise_std}, {accel_std}, {deficit_step_std}, {dt}")
    F = deficit_transition(dt)
    B = np.array([[dt * dt], [dt], [0.0]])
    H = np.array([[1.0, 0.0, 0.0]])
    Q = accel_std**2 * (B @ B.T) + np.diag([0.0, 0.0, deficit_step_std**2])
    R = np.array([[noise_std**2]])
    P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    K = P @ H.T / (H @ P @ H.T + R)
    return float(K[0, 0]), float(K[1, 0]), float(K[2, 0])


def deficit_gain_schedule(noise_std: float, accel_std: float, deficit_step_std: float,
                          dt: float, tol: float = 1e-3) -> list[tuple[float, float, float]]:
    """The gains of :class:`DeficitKalmanFilter` tick by tick after a reset, until they are
    within ``tol`` (relative, every component) of the steady ones of
    :func:`deficit_kalman_gain`.

    The start is the first reading of an arm at rest: position error covariance
    ``noise_std^2``, velocity known (0), deficit at its steady-state variance. With the steady
    gain from the start, the first reading's error (one ``noise_std``) leaks into the velocity
    at the filter's slow bandwidth (0.14 rad/s at 3 mrad, measured, docs/design.md).
    """
    F = deficit_transition(dt)
    B = np.array([[dt * dt], [dt], [0.0]])
    H = np.array([[1.0, 0.0, 0.0]])
    Q = accel_std**2 * (B @ B.T) + np.diag([0.0, 0.0, deficit_step_std**2])
    R = noise_std**2
    steady = np.array(deficit_kalman_gain(noise_std, accel_std, deficit_step_std, dt))
    P_pred = scipy.linalg.solve_discrete_are(F.T, H.T, Q, np.array([[R]]))
    w_var = float(((np.eye(3) - np.outer(steady, H)) @ P_pred)[2, 2])
    P = np.diag([R, 0.0, w_var])
    gains = []
    for _ in range(100000):
        P_pred = F @ P @ F.T + Q
        K = P_pred[:, 0] / (P_pred[0, 0] + R)
        P = P_pred - np.outer(K, P_pred[0])
        P = 0.5 * (P + P.T)
        if np.all(np.abs(K - steady) <= tol * np.abs(steady)):
            break
        gains.append((float(K[0]), float(K[1]), float(K[2])))
    return gains


def deficit_transition(dt: float) -> np.ndarray:
    """``F`` of :func:`deficit_kalman_gain` on ``[q, dq, w]`` (the deficit slows the arm)."""
    return np.array([[1.0, dt, -dt * dt], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]])


class DeficitKalmanFilter(EncoderKalmanFilter):
    """:class:`EncoderKalmanFilter` with the acceleration deficit as a third state per joint.

    For a plant with a disturbance observer (the realistic one): the filter predicts each step
    with the acceleration ``u`` of :meth:`observe` less its own deficit ``w``, ``u`` being what
    the model expects of the step (:class:`executor.deficit_sensing.DeficitSensing`: the
    forward dynamics of the torque that acted less the friction law), so that a deficit the
    arm meets does not bias the velocity; :attr:`deficit` is ``w`` (docs/design.md,
    "Executor: brake", "The noisy brake"). After :meth:`reset` the gains follow the covariance
    from the first reading (:func:`deficit_gain_schedule`), then stay at :attr:`gain`.

    Parameters
    ----------
    noise_std, accel_std, dt, rng, n_joints
        As :class:`EncoderKalmanFilter`.
    deficit_step_std : float
        Std of the deficit's change per tick (rad/s^2), > 0.

    Attributes
    ----------
    gain : tuple of float
        ``(k_q, k_dq, k_w)`` from :func:`deficit_kalman_gain`.
    deficit : list of float
        The estimated deficit (rad/s^2).
    """

    def __init__(self, noise_std: float, accel_std: float, dt: float,
                 rng: np.random.Generator, n_joints: int = 7,
                 deficit_step_std: float = 0.05) -> None:
        super().__init__(noise_std, accel_std, dt, rng, n_joints)
        self.gain = deficit_kalman_gain(noise_std, accel_std, deficit_step_std, dt)
        self._schedule = deficit_gain_schedule(noise_std, accel_std, deficit_step_std, dt)
        self.deficit = [0.0] * self.n
        self._tick = 0

    def reset(self, q: Sequence[float], dq: Sequence[float]) -> tuple[list[float], list[float]]:
        """Start from the first reading at rest: the gains then follow the filter's covariance
        from that start (:func:`deficit_gain_schedule`) until they reach the steady ones."""
        self.deficit = [0.0] * self.n
        self._tick = 0
        return super().reset(q, dq)

    def observe(self, q: Sequence[float], dq: Sequence[float], u: Sequence[float]
                ) -> tuple[list[float], list[float]]:
        y = self._read(q)
        dt = self.dt
        tick, schedule = self._tick, self._schedule
        if tick < len(schedule):
            kq, kv, kw = schedule[tick]
            self._tick = tick + 1
        else:
            kq, kv, kw = self.gain
        q_est, dq_est, w_est = [], [], []
        for qj, vj, wj, uj, yj in zip(self._q, self._dq, self.deficit, u, y, strict=True):
            v_pred = vj + (uj - wj) * dt
            q_pred = qj + v_pred * dt
            r = yj - q_pred
            q_est.append(q_pred + kq * r)
            dq_est.append(v_pred + kv * r)
            w_est.append(wj + kw * r)
        self._q, self._dq, self.deficit = q_est, dq_est, w_est
        return q_est, dq_est


#: The deficit's change per tick the realistic plant's filter models (rad/s^2): docs/design.md,
#: "Executor: brake", "The noisy brake".
DEFICIT_STEP_STD = 0.05


def make_estimator(noise_std: float, accel_std: float, dt: float,
                   rng: np.random.Generator, n_joints: int = 7,
                   deficit_step_std: float | None = None) -> StateEstimator:
    """:class:`IdealSensing` for ``noise_std == 0``, else :class:`EncoderKalmanFilter`, or
    :class:`DeficitKalmanFilter` with a ``deficit_step_std`` (rad/s^2 per tick)."""
    if noise_std == 0:
        return IdealSensing()
    if deficit_step_std is not None:
        return DeficitKalmanFilter(noise_std, accel_std, dt, rng, n_joints, deficit_step_std)
    return EncoderKalmanFilter(noise_std, accel_std, dt, rng, n_joints)


__all__ = ["DEFICIT_STEP_STD", "DeficitKalmanFilter", "EncoderKalmanFilter", "IdealSensing",
           "StateEstimator", "deficit_gain_schedule", "deficit_kalman_gain",
           "deficit_transition", "kalman_gain",
           "make_estimator"]
