"""Disturbance compensation outside the acceleration clip: the acceleration-deficit observer.

The computed-torque law sends ``tau = RNEA(q, dq, c)``; on the controller's model the arm then
accelerates at ``c``. Whatever the model lacks (joint friction above all, a payload, mismatched
inertials) takes an acceleration ``w`` away: the arm does ``ddq = c - w``. RNEA is linear in
the acceleration, so sending ``c = u + z`` with ``z`` an estimate of ``w`` makes the arm do
``ddq = u + (z - w)``, i.e. the clipped command ``u`` itself once ``z`` has converged: the
acceleration, jerk and velocity limits then bound what the arm does, and the disturbance
rejection does not eat into them (docs/design.md, "Executor: gains for the realistic plant").

The estimate, per joint, from the velocity the controller knows (the estimator's)::

    a_k = (dq_k - dq_{k-1}) / dt                    measured acceleration of the last step
    w_k = c_{k-1-D} - a_k                           deficit: what was sent minus what was done
    z_k = clip(z_{k-1} + dt / (T + dt) (w_k - z_{k-1}), -z_max, z_max)

``D`` is the interface's delay in periods (the step between ticks ``k-1`` and ``k`` acted the
command of tick ``k-1-D``), ``T`` the time constant of the first-order low-pass. With the model
exact but for a disturbance, ``w_k`` is the disturbance itself (delayed): ``z`` does not feed
back into its own estimate, so the observer is stable whatever ``T``; with the inertia wrong by
a factor ``r`` (plant over model), ``z`` feeds back with gain ``1 - 1/r``, stable for ``r >
1/2``. The bound is on the compensating torque ``M(q) z``: where some joint's exceeds its
``d_max`` (N m), ``z`` is scaled back whole (its direction kept) until none does. It is the
anti-windup for a deficit that is not a disturbance to cancel, e.g. a contact: the deficit of a
blocked joint would grow without end (``c`` contains ``z``).

With a ``source`` (the realistic plant under encoder noise, :mod:`executor.deficit_sensing`)
``w_k`` is that estimator's deficit relative to the acting command instead of the difference
of the velocity (docs/design.md, "Executor: brake", "The noisy brake").
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

#: Time constant of the observer's low-pass (s): measured 10-30 ms, docs/design.md.
OBSERVER_TIME_CONSTANT_S = 0.01
#: Bound of the compensating torque, as a fraction of each joint's torque limit (8.7 N m on
#: joints 1-4, 1.2 N m on 5-7: at least twice the largest identified friction of each joint).
DISTURBANCE_FRACTION = 0.1


class AccelerationObserver:
    """The acceleration-deficit observer of the module docstring.

    Parameters
    ----------
    dt : float
        Control period (s), > 0.
    d_max : sequence of float
        Bound of the compensating torque per joint (N m), > 0.
    time_constant : float
        ``T`` (s), >= 0.
    delay_periods : int
        ``D``: periods between the state a torque is computed from and the step it acts in.

    Attributes
    ----------
    z : list of float
        The current estimate (rad/s^2).
    n_bounded : int
        Ticks at which some joint's estimate was held at its bound since :meth:`reset`.
    """

    def __init__(self, dt: float, d_max: Sequence[float],
                 time_constant: float = OBSERVER_TIME_CONSTANT_S, delay_periods: int = 0) -> None:
        if not (dt > 0 and time_constant >= 0 and delay_periods >= 0
                and all(d > 0 for d in d_max)):
            raise ValueError(f"need dt > 0, time_constant >= 0, delay_periods >= 0 and d_max > 0,"
                             f" got {dt}, {time_constant}, {delay_periods}, {list(d_max)}")
        self.dt, self.time_constant = float(dt), float(time_constant)
        self.delay_periods = int(delay_periods)
        self.d_max = [float(d) for d in d_max]
        #: An estimator with a ``deficit`` (rad/s^2; :class:`executor.sensing.
        #: DeficitKalmanFilter`) read instead of differencing the velocity; None: difference.
        self.source = None
        self._beta = dt / (time_constant + dt)
        self.reset()

    def reset(self) -> None:
        """Forget the history: ``z = 0`` until ``D + 1`` commands have been sent."""
        self.z = [0.0] * len(self.d_max)
        self._sent: deque[list[float]] = deque(maxlen=self.delay_periods + 1)
        self._dq: Sequence[float] | None = None
        self.n_bounded = 0

    def update(self, dq: Sequence[float], inertia: np.ndarray) -> list[float]:
        """The estimate ``z_k`` (rad/s^2) at the velocity ``dq`` (rad/s) just measured.

        ``inertia`` is the model's mass matrix ``M(q)`` at this tick (kg m^2, symmetric), for
        the bound.
        """
        if self.source is not None:
            # The estimator's own deficit (it has the acting command in its model).
            beta = self._beta
            z = [zj + beta * (wj - zj) for zj, wj in zip(self.z, self.source.deficit,
                                                         strict=True)]
            self.z, bounded = _bounded(z, inertia, self.d_max)
            self.n_bounded += bounded
        elif (w := self.measured_deficit(dq)) is not None:
            beta = self._beta
            z = [zj + beta * (wj - zj) for zj, wj in zip(self.z, w, strict=True)]
            self.z, bounded = _bounded(z, inertia, self.d_max)
            self.n_bounded += bounded
        self._dq = dq
        return self.z

    @property
    def smoothing(self) -> float:
        """The low-pass step ``beta = dt / (T + dt)`` of :meth:`update` (1)."""
        return self._beta

    def measured_deficit(self, dq: Sequence[float]) -> list[float] | None:
        """``w_k = c_{k-D} - (dq_k - dq_{k-1}) / dt`` (rad/s^2): the acceleration the arm fell
        short of in the step just measured, at the velocity ``dq`` (rad/s) read now and the
        one :meth:`update` read last; None before a velocity and ``D + 1`` commands."""
        acting = self.acting()
        if self._dq is None or acting is None:
            return None
        inv_dt = 1.0 / self.dt
        return [cj - (vj - pj) * inv_dt for cj, vj, pj in zip(acting, dq, self._dq,
                                                               strict=True)]

    def acting(self) -> list[float] | None:
        """The sent acceleration (rad/s^2) that acted in the step just run (``D`` ticks before
        the last one); None before ``D + 1`` commands."""
        return self._sent[0] if len(self._sent) == self._sent.maxlen else None

    def sent(self, c: Sequence[float]) -> None:
        """Record the acceleration ``c = u + z`` (rad/s^2) whose torque was sent this tick."""
        self._sent.append(list(c))


def _bounded(z: list[float], inertia: np.ndarray, d_max: Sequence[float]) -> tuple[list, bool]:
    """``z`` scaled back whole so that every joint's ``|(M z)_j| <= d_max_j``."""
    torque = inertia @ np.array(z)
    excess = max(abs(t) / d for t, d in zip(torque.tolist(), d_max, strict=True))
    if excess > 1.0:
        return [zj / excess for zj in z], True
    return z, False


__all__ = ["DISTURBANCE_FRACTION", "OBSERVER_TIME_CONSTANT_S", "AccelerationObserver"]
