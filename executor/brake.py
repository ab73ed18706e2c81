"""Braking the joints to rest after a fault: :class:`JointBrake`.

Safe by construction (docs/design.md, "Executor: brake"):

- the stop is planned once, when the fault is detected, from the state the controller knows
  (the estimate and the last commanded acceleration): ruckig's velocity interface to zero
  velocity and acceleration, each joint on its own (no synchronization, so each stops in its
  shortest distance), within a fraction :data:`BRAKE_FRACTION` of the acceleration and jerk
  limits, which leaves the feedback that keeps the arm on it room within the limits;
- if some joint would then stop beyond a position limit, it is planned again at the full limits
  (the watchdog's stop check, :class:`executor.faults.Watchdog`, guarantees that this one stops
  inside from every state it lets through);
- its position reference is clamped to the position limits, its velocity never grows in
  magnitude beyond what the start state's acceleration forces under the jerk limit;
- whatever the feedback asks for on top, the commanded acceleration passes through
  :class:`executor.joint_control.JointTorqueControl`'s acceleration, jerk and velocity limits,
  and the torque is clipped to its limits;
- on the realistic plant, noise-free, the joint control also bounds the acceleration it
  predicts the arm to do from the deficit just measured (within the braking box and the jerk
  box); under encoder noise it keeps the change of the sent acceleration within the jerk box
  less what the joint friction may change by in a step (:mod:`executor.friction_reserve`);
- on the realistic plant it narrows its braking box by the disturbance
  observer's compensation, down to :data:`BRAKE_FLOOR` of the limits; given that ``floor``,
  a stop at :data:`BRAKE_FRACTION` is kept only if decelerating at the floor also stays inside
  the position limits (else the full limits, whose box is not narrowed).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import ruckig

from executor.errors import ShapingError

#: Fraction of the acceleration and jerk limits the planned stop uses (the rest is headroom for
#: the feedback that tracks it).
BRAKE_FRACTION = 0.8
#: Fraction of the acceleration limits below which the joint control never narrows the braking
#: box (:meth:`executor.joint_control.JointTorqueControl.braking`: by the observer's ``|z|``
#: on the realistic plant). A stop at the fraction is used only if the same stop with its
#: deceleration at this floor also stays inside the position limits.
BRAKE_FLOOR = 0.5


class JointBrake:
    """Bring the joints to rest within their limits (ruckig, offline, one plan per stop).

    Parameters
    ----------
    q_min, q_max : numpy.ndarray, shape (n_joints,)
        Position limits (rad).
    a_max, j_max : numpy.ndarray, shape (n_joints,)
        Joint acceleration (rad/s^2) and jerk (rad/s^3) limits.
    dt : float
        Control period (s).
    floor : float, optional
        Where the joint control may narrow the braking box down to :data:`BRAKE_FLOOR` of the
        acceleration limits (an observer's compensation, on the realistic plant): that
        fraction. A stop at :data:`BRAKE_FRACTION` is then kept only if the same stop
        decelerating at ``floor`` also stays inside the position limits (else the full limits,
        whose box is not narrowed). None: no such check.

    Attributes
    ----------
    duration : float
        Length of the planned stop (s).
    fraction : float
        Fraction of the limits the planned stop uses (:data:`BRAKE_FRACTION`, or 1 where that
        would cross a position limit).
    done : bool
        True once the reference has come to rest.
    """

    def __init__(self, q_min: np.ndarray, q_max: np.ndarray, a_max: np.ndarray,
                 j_max: np.ndarray, dt: float, floor: float | None = None) -> None:
        n = int(np.size(a_max))
        self.floor = floor
        self.q_min, self.q_max = np.asarray(q_min, float), np.asarray(q_max, float)
        self.a_max, self.j_max = np.asarray(a_max, float), np.asarray(j_max, float)
        self.dt = float(dt)
        self._otg = ruckig.Ruckig(n)
        self._inp = ruckig.InputParameter(n)
        self._inp.control_interface = ruckig.ControlInterface.Velocity
        self._inp.synchronization = ruckig.Synchronization.No
        self._inp.max_velocity = [np.inf] * n
        self._inp.target_velocity = [0.0] * n
        self._inp.target_acceleration = [0.0] * n
        self._traj = ruckig.Trajectory(n)
        self._q: list[list[float]] = []
        self._dq: list[list[float]] = []
        self._k = 0
        self.duration = 0.0
        self.fraction = BRAKE_FRACTION
        self.done = True

    def start(self, q: Sequence[float], dq: Sequence[float], ddq: Sequence[float]) -> None:
        """Plan the stop from joint state ``q`` (rad), ``dq`` (rad/s), ``ddq`` (rad/s^2).

        ``ddq`` is clipped to the acceleration limits first (a command never exceeds them).
        The stop is kept as its velocities at every tick and the positions they integrate to
        the way the plant integrates (``q[k+1] = q[k] + dq[k+1] dt``, semi-implicit Euler), so
        that an arm following it exactly has no position error to correct.

        Raises
        ------
        ShapingError
            If ruckig rejects the state (non-finite values).
        """
        inp = self._inp
        q0 = np.asarray(q, float)
        inp.current_position = q0.tolist()
        inp.current_velocity = [float(x) for x in dq]
        inp.current_acceleration = np.clip(np.asarray(ddq, float), -self.a_max,
                                           self.a_max).tolist()
        for fraction in (BRAKE_FRACTION, 1.0):
            position, velocity = self._stop(q0, fraction)
            if fraction == 1.0 or (self._inside(position) and (
                    self.floor is None or self._inside(self._stop(q0, fraction,
                                                                  self.floor)[0]))):
                break
        self.fraction = fraction
        self.duration = self._traj.duration
        self._q = np.clip(position, self.q_min, self.q_max).tolist()
        self._dq = velocity.tolist()
        self._k = -1
        self.done = False

    def _stop(self, q0: np.ndarray, fraction: float, acceleration: float | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of the stop at ``fraction`` of the jerk limits and
        ``acceleration`` (default ``fraction``) of the acceleration limits, one row a tick."""
        self._plan(fraction, acceleration)
        n = int(np.ceil(self._traj.duration / self.dt)) + 2
        velocity = np.array([self._traj.at_time(k * self.dt)[1] for k in range(n)])
        velocity[-1] = 0.0
        position = q0 + self.dt * np.cumsum(np.vstack([np.zeros_like(q0), velocity[1:]]),
                                            axis=0)
        if acceleration is not None:
            self._plan(fraction)  # the trajectory kept is the stop's own
        return position, velocity

    def _inside(self, position: np.ndarray) -> bool:
        return bool(np.all(position >= self.q_min) and np.all(position <= self.q_max))

    def _plan(self, fraction: float, acceleration: float | None = None) -> None:
        acceleration = fraction if acceleration is None else acceleration
        self._inp.max_acceleration = (acceleration * self.a_max).tolist()
        self._inp.max_jerk = (fraction * self.j_max).tolist()
        try:
            self._otg.calculate(self._inp, self._traj)
        except ruckig.RuckigError as exc:
            raise ShapingError(f"ruckig could not plan the joint stop: {exc}") from exc

    def step(self) -> tuple[list[float], list[float], list[float]]:
        """The stop's next tick: ``(q, dq, dq_next)`` as lists of ``n_joints`` floats.

        The first call after :meth:`start` gives the start state, each further one the state a
        period later, then rest. ``q`` (rad, clamped to the position limits) and ``dq`` (rad/s)
        are the reference at the tick, ``dq_next`` (rad/s) the velocity a period after it: the
        computed torque's feedforward acceleration is ``(dq_next - dq) / dt``.
        """
        last = len(self._q) - 1
        self._k = k = min(self._k + 1, last)
        self.done = k >= last - 1
        return self._q[k], self._dq[k], self._dq[min(k + 1, last)]


__all__ = ["BRAKE_FLOOR", "BRAKE_FRACTION", "JointBrake"]
