"""Braking the joints to rest after a fault: :class:`JointBrake` (ruckig's velocity interface)."""

from __future__ import annotations

import numpy as np
import ruckig

from executor.errors import ShapingError


class JointBrake:
    """Bring the joints to rest within their acceleration and jerk limits (ruckig, online).

    Ruckig's velocity interface with a zero target velocity is the time-optimal jerk-limited
    stop; one update per control tick yields the joint reference to track while braking.

    Parameters
    ----------
    a_max, j_max : numpy.ndarray, shape (n_joints,)
        Joint acceleration (rad/s^2) and jerk (rad/s^3) limits.
    dt : float
        Control period (s).
    """

    def __init__(self, a_max: np.ndarray, j_max: np.ndarray, dt: float) -> None:
        n = int(np.size(a_max))
        self.a_max = np.asarray(a_max, float)
        self._otg = ruckig.Ruckig(n, dt)
        self._inp = ruckig.InputParameter(n)
        self._out = ruckig.OutputParameter(n)
        self._inp.control_interface = ruckig.ControlInterface.Velocity
        self._inp.max_velocity = [np.inf] * n
        self._inp.max_acceleration = self.a_max.tolist()
        self._inp.max_jerk = np.asarray(j_max, float).tolist()
        self._inp.target_velocity = [0.0] * n
        self._inp.target_acceleration = [0.0] * n
        self.done = False

    def start(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> None:
        """Start braking from joint state ``q`` (rad), ``dq`` (rad/s), ``ddq`` (rad/s^2).

        The acceleration is clipped to the limits: ruckig needs a state it can act from, and
        an over-limit measured acceleration is a transient it cannot be asked to keep.
        """
        self._inp.current_position = np.asarray(q, float).tolist()
        self._inp.current_velocity = np.asarray(dq, float).tolist()
        self._inp.current_acceleration = np.clip(ddq, -self.a_max, self.a_max).tolist()
        self._otg.reset()
        self.done = False

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The braking reference one period later: ``(q, dq, ddq)``, each ``(n_joints,)``.

        Raises
        ------
        ShapingError
            If ruckig rejects the state.
        """
        try:
            result = self._otg.update(self._inp, self._out)
        except ruckig.RuckigError as exc:
            raise ShapingError(f"ruckig could not plan the joint stop: {exc}") from exc
        out = self._out
        state = (np.array(out.new_position), np.array(out.new_velocity),
                 np.array(out.new_acceleration))
        out.pass_to_input(self._inp)
        self.done = result == ruckig.Result.Finished
        return state


__all__ = ["JointBrake"]
