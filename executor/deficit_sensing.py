"""The realistic plant's sensing under encoder noise: the deficit filter and the model it uses.

The deficit filter (:class:`executor.sensing.DeficitKalmanFilter`) predicts each step with an
acceleration ``a`` less its own deficit state. Here ``a`` is the model's forward dynamics of
the torque that acted in the step (the interface reports it; the controller keeps its commands
inside the interface's rate box, so it is the torque sent a period before) less the identified
joint friction law (Gaz et al., the one the friction feedforward uses) at the filter's own
velocity::

    a_k = ABA(q^_k, dq^_k, tau_k - tau_f(dq^_k))

so the friction, the deficit that dominates on the realistic plant and flips sign with the
velocity, is in the filter's model: the velocity is not biased by it, and the filter's deficit
state only carries what the law and the model miss. The observer
(:class:`executor.disturbance.AccelerationObserver`) then low-passes the deficit relative to
the command that acted, ``c_{k-D} - a_k + w^_k`` (:attr:`DeficitSensing.deficit`), instead of
differencing the velocity. Measured in docs/design.md ("Executor: brake", "The noisy brake").
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from executor.disturbance import AccelerationObserver
from executor.plant_friction import GazFriction
from executor.sensing import DeficitKalmanFilter


class DeficitSensing:
    """The filter's prediction and the observer's input of the module docstring.

    Parameters
    ----------
    estimator : DeficitKalmanFilter
        The filter (its previous estimate is the state the model is evaluated at).
    observer : AccelerationObserver
        The controller's observer: it reads :attr:`deficit` (set as its ``source``).
    model, data : pinocchio.Model, pinocchio.Data
        The controller's model.
    friction : GazFriction, optional
        The friction law of the model (default: the identified one, unscaled).

    Attributes
    ----------
    deficit : list of float
        The deficit relative to the acting command (rad/s^2), after the last :meth:`observe`.
    predicted : list of float
        The acceleration the filter predicted the last step with (rad/s^2): ``a_k``.
    """

    def __init__(self, estimator: DeficitKalmanFilter, observer: AccelerationObserver,
                 model: pin.Model, data: pin.Data, friction: GazFriction | None = None) -> None:
        self.estimator, self.observer = estimator, observer
        self.model, self.data = model, data
        self.friction = GazFriction() if friction is None else friction
        self.deficit = [0.0] * estimator.n
        self.predicted = [0.0] * estimator.n
        observer.source = self

    def observe(self, q: Sequence[float], dq: Sequence[float], applied: Sequence[float] | None,
                sent: Sequence[float]) -> tuple[list[float], list[float]]:
        """The estimate ``(q, dq)`` (rad, rad/s) after a step.

        Parameters
        ----------
        q, dq : sequence of float
            The simulator's joint state after the step (rad, rad/s; only ``q`` is read, with
            noise).
        applied : sequence of float or None
            The motor torques that acted in the step (N m); None before the first step.
        sent : sequence of float
            The last sent acceleration ``u + z`` (rad/s^2), used while the observer has no
            acting command yet.
        """
        est = self.estimator
        acting = self.observer.acting()
        if applied is None or acting is None:
            a = list(sent)
        else:
            v = np.array(est._dq)
            torque = np.asarray(applied, dtype=float) - self.friction.torque(v)
            a = pin.aba(self.model, self.data, np.array(est._q), v, torque).tolist()
        self.predicted = a
        q_est, dq_est = est.observe(q, dq, a)
        c = a if acting is None else acting
        self.deficit = [cj - aj + wj for cj, aj, wj in zip(c, a, est.deficit, strict=True)]
        return q_est, dq_est


__all__ = ["DeficitSensing"]
