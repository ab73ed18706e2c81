"""Joint control: computed torque on a joint reference, within the joint and torque limits.

Every tick the commanded joint acceleration is

``u* = (dq_next - dq_ref) / dt + Kp (q_ref - q) + Kd (dq_ref - dq)``

(feedforward of the reference, which holds each velocity for one period, plus PD feedback on
the state the controller knows, ``q`` and ``dq``), and the command is ``u = clip(u*, lo, hi)``
with, per joint,

``hi = min(a_max, u_prev + j_max dt)``, ``lo = max(-a_max, u_prev - j_max dt)``

(acceleration and jerk limits, each kept :data:`COMMAND_MARGIN` inside; ``u_prev`` is the
previous command) narrowed to ``[(-v_max - dq) / dt, (v_max - dq) / dt]`` as far as that box
allows, so that the next velocity stays within its limit (or, beyond it already, returns at the
largest rate allowed). The torque is ``tau = RNEA(q, dq, u)`` (the controller's model). Where it
would exceed ``tau_max`` the command is instead the acceleration nearest ``u`` within the same
box whose torque ``M(q) u + h(q, dq)`` is within the limits (one small QP, DAQP, only on such
ticks; if the box and the torque limits leave nothing, the acceleration limits alone, then the
torque limits alone); the torque is clipped to ``tau_max`` all the same before it is sent.

With a ``friction`` model (the realistic plant, docs/design.md, "Executor: gains for the
realistic plant") its torque at the reference velocity a period ahead, ``tau_f(dq_next)``, is
added as feedforward: the torque acts one period after it is computed, when the reference
velocity is ``dq_next``; while braking it is held at its last value (docs/design.md, "Friction
feedforward while braking").

With an ``observer`` (:class:`executor.disturbance.AccelerationObserver`, the realistic plant)
the torque is ``tau = RNEA(q, dq, u + z)``: ``z`` (rad/s^2) is the estimate of the acceleration
the unmodelled dynamics take away, added *outside* the clip, so that the limits bound what the
arm does (``u``) rather than the disturbance's rejection, and the torque bounds below apply to
the total (the QP solves for ``u`` with ``M z`` in the torque). :attr:`sent` is ``u + z``, the
acceleration the model expects from the torque sent (the estimator predicts with it). Under
encoder noise (the observer reading the deficit filter) every tick that is not braking also
keeps the sent acceleration's change, the friction feedforward's included, within the jerk box
less the friction's possible change (:meth:`BrakingBoxes._within_tracking_reserve`;
docs/design.md, "The friction's jerk while tracking"); noise-free and on the ideal plant that
code does not run.

With ``tau_rate_max`` (N m/s; the realistic plant's interface, libfranka's 1000 N m/s) the
torque bounds are narrowed to ``tau_prev +- (1 - COMMAND_MARGIN) tau_rate_max dt`` around the
previous torque sent, and the same QP finds the acceleration nearest ``u`` whose torque is
within them: the interface then never has to cut a command, and the arm's acceleration is the
one the controller chose (a cut made by the interface alone changes every joint's acceleration
through the coupled inertia, beyond the jerk limits).

These are the limits of the real interface (libfranka rejects commands beyond them): with the
simulator's dynamics equal to the model's, the executed acceleration is ``u`` up to the
estimate's error, within the acceleration, jerk and torque limits whatever the reference or the
feedback ask for. A tick at which ``u != u*`` is counted (``command_limited`` in the log).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
import qpsolvers

from controllers.panda import PandaModel
from executor.brake import BRAKE_FLOOR, BRAKE_FRACTION
from executor.braking_box import BrakingBoxes
from executor.disturbance import AccelerationObserver
from executor.errors import SettingsError
from executor.friction_reserve import (
    FrictionReserve,
    TrackingReserve,
    friction_reserve_for,
    inverse_inertia_bound,
)
from executor.plant_friction import GazFriction

_array = np.array
_rnea = pin.rnea
#: Fraction of the acceleration, jerk and velocity limits the commands are kept below: it covers
#: the difference between the model's acceleration at the estimated state and the plant's at the
#: true one (up to 1.25 % measured with 1-3 mrad of encoder noise and the command held at its
#: bound; docs/design.md, "Executor: brake").
COMMAND_MARGIN = 0.02
#: Half of what the planned stop (:data:`executor.brake.BRAKE_FRACTION` of the limits) leaves
#: under the kept ones: the acceleration box while braking is that much above the stop's.
BRAKE_HEADROOM = 0.5 * (1.0 - COMMAND_MARGIN - BRAKE_FRACTION)


class JointTorqueControl(BrakingBoxes):
    """Computed torque with limits on the commanded acceleration (see the module docstring).

    Parameters
    ----------
    robot : PandaModel
        The controller's model and the joint limits.
    kp, kd : float
        Gains (1/s^2, 1/s).
    dt : float
        Control period (s).
    friction : object with ``torque(dq) -> ndarray``, optional
        Joint friction to compensate (N m at rad/s), e.g.
        :class:`executor.plant_friction.GazFriction`; None: none.
    tau_rate_max : float, optional
        Torque-rate limit to keep the commands within (N m/s); None: none.
    observer : AccelerationObserver, optional
        Disturbance compensation outside the clip (the torque is ``RNEA(q, dq, u + z)``);
        None: none.
    acceleration_margin : float
        What the acceleration box is narrowed by on every joint (rad/s^2), >= 0: the bound of
        the observer's noise that passes outside the clip
        (:func:`executor.noise_margin.noise_margins`); 0 (no noise): none.
    jerk_margin : float
        The same for the jerk box (rad/s^3), >= 0.

    Attributes
    ----------
    a_max : list of float
        The acceleration bound of the commands (rad/s^2): ``1 - COMMAND_MARGIN`` of the limit,
        less ``acceleration_margin``.
    acceleration_margin, jerk_margin : float
        The margins the boxes were narrowed by (rad/s^2, rad/s^3).
    u : list of float
        The last commanded acceleration (rad/s^2), within the limits.
    sent : list of float
        The last ``u + z`` (rad/s^2): ``u`` without an observer.
    n_limited : int
        Ticks at which the command was cut since :meth:`reset`.
    n_torque_limited : int
        Of those, the ticks at which the torque limits cut it.
    """

    def __init__(self, robot: PandaModel, kp: float, kd: float, dt: float,
                 friction=None, tau_rate_max: float | None = None,
                 observer: AccelerationObserver | None = None,
                 acceleration_margin: float = 0.0, jerk_margin: float = 0.0) -> None:
        lim = robot.limits
        self.friction, self.observer = friction, observer
        self._dtau = None if tau_rate_max is None else (1.0 - COMMAND_MARGIN) * tau_rate_max * dt
        self.model, self.data = robot.model, robot.data
        self._lower = np.tril_indices(robot.model.nv, -1)
        self.kp, self.kd, self.dt = float(kp), float(kd), float(dt)
        keep = 1.0 - COMMAND_MARGIN
        a_box, j_box = keep * lim.a_max, keep * lim.j_max
        if acceleration_margin != 0.0 or jerk_margin != 0.0:
            # Without noise the boxes are exactly the kept limits (bit for bit).
            a_box, j_box = a_box - float(acceleration_margin), j_box - float(jerk_margin)
            if not (acceleration_margin >= 0 and jerk_margin >= 0 and np.all(a_box > 0)
                    and np.all(j_box > 0)):
                raise SettingsError(
                    f"the margins {acceleration_margin} rad/s^2 and {jerk_margin} rad/s^3 must "
                    f"be >= 0 and leave every joint's box open (kept limits "
                    f"{(keep * lim.a_max).tolist()} rad/s^2, {(keep * lim.j_max).tolist()} "
                    "rad/s^3)")
        self.acceleration_margin, self.jerk_margin = float(acceleration_margin), float(jerk_margin)
        self.a_max = a_box.tolist()
        self.tau_max = lim.tau_max.tolist()
        self._tau_max = lim.tau_max.copy()
        self._a, self._jdt = a_box, j_box * dt
        self._v = keep * lim.v_max
        self.n_torque_limited = 0
        v_max = keep * lim.v_max
        # Per joint: (a, j dt, speed beyond which the velocity bound can bind, v / dt) of the
        # kept limits, as Python floats (1 kHz loop).
        self._joints = list(zip(self.a_max, (j_box * dt).tolist(),
                                (v_max - 2.0 * lim.a_max * dt).tolist(), (v_max / dt).tolist(),
                                strict=True))
        self._limits_a, self._track = lim.a_max, (self.a_max, self._a, self._joints)
        # Noise-free sensing: the deficit the arm met in the last step is known exactly, and the
        # brake bounds the acceleration it predicts the arm to do (_within_predicted_box).
        self._predicting = observer is not None and acceleration_margin == 0.0 \
            and jerk_margin == 0.0
        #: Under noise, the friction's change the braking jerk box reserves (from the observer's
        #: deficit filter, at the first :meth:`braking`; :meth:`_within_friction_reserve`).
        self.friction_reserve: FrictionReserve | None = None
        #: Under noise, the same reserve on tracking ticks (made by :meth:`reset`), else None.
        self._tracking: TrackingReserve | None = None
        #: Noise-free, the reserve without a velocity band (at the first braking), else None.
        self._exact_reserve: FrictionReserve | None = None
        self.reset()

    def braking(self, fraction: float) -> None:
        """Narrow the acceleration box for a stop planned at ``fraction`` of the limits.

        The box becomes ``min(a_box, (fraction + BRAKE_HEADROOM) a_max)`` per joint: of the
        headroom the planned stop leaves under the kept limits, half goes to the feedback that
        tracks it and half to the observer's residual ``z - w``, which passes outside the clip
        and grows while braking (the friction changes with the falling velocity faster than the
        observer follows; docs/design.md, "Executor: gains for the realistic plant"). With an
        observer, the box is narrowed by its ``|z|`` on both sides on every tick, not below
        :data:`executor.brake.BRAKE_FLOOR` of the limits
        (:meth:`_within_sent_box`), so that what is sent, ``u + z``, stays within the box while
        ``|z|`` leaves room above the floor; a stop planned at the full limits (``fraction``
        1: a position limit is near) keeps the box. With an observer and no noise (both
        margins 0), the box and the jerk box then also bound the acceleration the arm is
        predicted to do, from the deficit it met in the step just measured
        (:meth:`_within_predicted_box`), at any ``fraction`` (docs/design.md, "Executor:
        brake"). With an observer, the change of the sent acceleration is kept within the jerk
        box less the friction's possible change (:meth:`_within_friction_reserve`: under noise
        over the filter's velocity band, noise-free at the known velocity), at any ``fraction``.
        The friction feedforward is held at the last one sent. Undone by :meth:`reset`.
        """
        # Until a braking box sets them (not the tracking reserve's).
        self._brake_bounds = self._tracking_box = None
        a_box = np.minimum(self._track[1], (fraction + BRAKE_HEADROOM) * self._limits_a)
        self.a_max, self._a = a_box.tolist(), a_box
        self._joints = [(a, *rest[1:]) for a, rest in zip(self.a_max, self._track[2],
                                                           strict=True)]
        if self.observer is not None and not self._predicting \
                and self.friction_reserve is None:
            self.friction_reserve = friction_reserve_for(self.observer.source, self.dt)
        if self.observer is not None and (fraction < 1.0 or self._predicting
                                          or self.friction_reserve is not None):
            self._sent_box = self.a_max
            self._floor = np.minimum(a_box, BRAKE_FLOOR * self._limits_a).tolist()
            self._narrowing, self._deficit = fraction < 1.0, None
        # Held: following the brake's falling velocity, its change M^-1 dtau_ff would come on
        # top of the jerk box the cuts above keep (docs/design.md).
        self._ff_held = None if self._ff_last is None else np.array(self._ff_last, dtype=float)
        if self._predicting and self._exact_reserve is None:
            self._exact_reserve = FrictionReserve(GazFriction(), 0.0, 0.0, self.dt)

    def reset(self, u: Sequence[float] | None = None) -> None:
        """Set the previous command (rad/s^2; default 0), zero :attr:`n_limited` and restore
        the tracking box (after :meth:`braking`)."""
        self.a_max, self._a, self._joints = self._track
        self._sent_box: list[float] | None = None
        self._brake_bounds: tuple[list[float], list[float]] | None = None
        self._tracking_box: tuple[float, list[float]] | None = None
        self.u = [0.0] * len(self.a_max) if u is None else [float(x) for x in u]
        self.sent = self.u
        self.n_limited = self.n_torque_limited = 0
        self._tau_prev: list[float] | None = None
        self._ff_prev: list[float] | None = None
        #: The friction feedforward of the last command (N m) and, while braking, the one held.
        self._ff_last = self._ff_held = None
        if self.observer is not None:
            self.observer.reset()
            if not self._predicting and self._tracking is None:
                self._start_tracking_reserve()

    def _start_tracking_reserve(self) -> None:
        """Under noise with the deficit filter: the reserve on tracking ticks (and the one of
        :meth:`braking`, from the same filter); noise-free or without it, nothing."""
        if self.friction_reserve is None:
            self.friction_reserve = friction_reserve_for(self.observer.source, self.dt)
        if self.friction_reserve is not None:
            self._tracking = TrackingReserve(self.friction_reserve, self._track[0],
                                             self.acceleration_margin,
                                             inverse_inertia_bound(self.model))

    def _limited_acceleration(self, q: Sequence[float], dq: Sequence[float],
                              q_ref: Sequence[float], dq_ref: Sequence[float],
                              dq_next: Sequence[float], ff: np.ndarray | None = None
                              ) -> tuple[list[float], list[float], bool]:
        """PD acceleration toward the reference, cut to the jerk, acceleration and velocity
        boxes (while braking the braking boxes, while tracking under noise the tracking
        reserve, with ``ff`` this tick's friction feedforward, N m): this tick's ``u``
        (rad/s^2, also stored), the previous one, and whether any joint was cut."""
        inv_dt, kp, kd = 1.0 / self.dt, self.kp, self.kd
        u, limited = [], False
        for qj, vj, rj, wj, nj, pj, (a, jdt, near, v_dt) in zip(
                q, dq, q_ref, dq_ref, dq_next, self.u, self._joints, strict=True):
            want = (nj - wj) * inv_dt + kp * (rj - qj) + kd * (wj - vj)
            # Comparisons, not min/max: a NaN fails them all and stays NaN (then the plant
            # refuses the torque: simulation_error).
            x = want
            if x > pj + jdt:    # jerk
                x = pj + jdt
            elif x < pj - jdt:
                x = pj - jdt
            if x > a:           # acceleration
                x = a
            elif x < -a:
                x = -a
            if vj > near or vj < -near:
                # Within a_max dt of the velocity limit: keep the next velocity inside, as far
                # as the acceleration and jerk allow (beyond it already, brake as hard as that).
                hi, lo = min(a, pj + jdt), max(-a, pj - jdt)
                top, bottom = v_dt - vj * inv_dt, -v_dt - vj * inv_dt
                if x > top:
                    x = top if top > lo else lo
                elif x < bottom:
                    x = bottom if bottom < hi else hi
            if x != want:
                limited = True
            u.append(x)
        if self._sent_box is not None:
            limited = self._within_braking_boxes(u, dq, q) or limited
        elif self._tracking is not None:
            limited = self._within_tracking_reserve(u, q, dq, ff) or limited
        previous, self.u = self.u, u
        return u, previous, limited

    def command(self, q: Sequence[float], dq: Sequence[float], q_ref: Sequence[float],
                dq_ref: Sequence[float], dq_next: Sequence[float]
                ) -> tuple[list[float], list[float], list[float], bool]:
        """The commanded acceleration ``u`` (rad/s^2), ``tau_cmd = RNEA(q, dq, u)``, ``tau``
        clipped to the torque limits (N m), and whether ``u`` was cut to the limits.

        Parameters
        ----------
        q, dq : sequence of float, shape (7,)
            The joint state the controller knows (rad, rad/s).
        q_ref, dq_ref : sequence of float, shape (7,)
            Joint reference at this tick (rad, rad/s).
        dq_next : sequence of float, shape (7,)
            Reference velocity a period later (rad/s).
        """
        ff = self._ff_held
        if ff is None and self.friction is not None:
            ff = self.friction.torque(dq_next)
        self._ff_last = ff
        u, previous, limited = self._limited_acceleration(q, dq, q_ref, dq_ref, dq_next, ff)
        q_arr, dq_arr = _array(q), _array(dq)
        M = None if self.observer is None else self._inertia(q_arr)
        z = None if M is None else self.observer.update(dq, M)
        c = u if z is None else [a + b for a, b in zip(u, z, strict=True)]
        tau_arr = _rnea(self.model, self.data, q_arr, dq_arr, _array(c))
        tau_cmd = (tau_arr if ff is None else tau_arr + ff).tolist()
        t_lo, t_hi = self._torque_box()
        tau = [lo if x < lo else hi if x > hi else x
               for x, lo, hi in zip(tau_cmd, t_lo, t_hi, strict=True)]
        if tau != tau_cmd and all(map(math.isfinite, tau_cmd)):
            u = self.u = self._within_torque(q_arr, dq_arr, np.array(u), np.array(previous),
                                             0.0 if ff is None else ff, t_lo, t_hi, z, M)
            c = u if z is None else [a + b for a, b in zip(u, z, strict=True)]
            tau_arr = _rnea(self.model, self.data, q_arr, dq_arr, _array(c))
            tau_cmd = (tau_arr if ff is None else tau_arr + ff).tolist()
            tau = [lo if x < lo else hi if x > hi else x
                   for x, lo, hi in zip(tau_cmd, t_lo, t_hi, strict=True)]
            limited = True
            self.n_torque_limited += 1
        self.sent = c
        if z is not None:
            self.observer.sent(c)
        if self._dtau is not None and all(map(math.isfinite, tau)):
            self._tau_prev = tau
        self.n_limited += limited
        return u, tau_cmd, tau, limited

    def _inertia(self, q: np.ndarray) -> np.ndarray:
        """The model's mass matrix ``M(q)`` (kg m^2), symmetric: crba fills the upper triangle,
        the lower one is copied from it (index arrays made once: no per-tick masks)."""
        M = pin.crba(self.model, self.data, q).copy()
        M[self._lower] = M.T[self._lower]
        return M

    def _torque_box(self) -> tuple[list[float], list[float]]:
        """Bounds of this tick's torque (N m): the limits, within the rate box if any."""
        m = self.tau_max
        if self._dtau is None or self._tau_prev is None:
            return [-x for x in m], m
        d = self._dtau
        return ([max(-x, p - d) for x, p in zip(m, self._tau_prev, strict=True)],
                [min(x, p + d) for x, p in zip(m, self._tau_prev, strict=True)])

    def _within_torque(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray,
                       previous: np.ndarray, ff: np.ndarray | float, t_lo: Sequence[float],
                       t_hi: Sequence[float], z: Sequence[float] | None = None,
                       M: np.ndarray | None = None) -> list[float]:
        """The acceleration nearest ``u`` in the command box whose torque (feedforward ``ff``
        and the compensation ``M z`` included) is within ``[t_lo, t_hi]``."""
        model, data = self.model, self.data
        t_lo, t_hi = np.asarray(t_lo), np.asarray(t_hi)
        if M is None:  # the observer's, at this q, if it ran
            M = self._inertia(q)
        h = pin.nonLinearEffects(model, data, q, dq) + ff
        if z is not None:
            h = h + M @ np.asarray(z)
        lo = np.maximum(-self._a, previous - self._jdt)
        hi = np.minimum(self._a, previous + self._jdt)
        G = np.vstack([M, -M])
        bound = np.concatenate([t_hi - h, h - t_lo])
        n = u.size
        boxes = [(lo, hi), (-self._a, self._a)]
        bounds = self._brake_bounds if self._sent_box is not None else None
        if self._sent_box is None and self._tracking is not None:
            # Tracking under noise: the solution nearest u without the reserve's box mostly
            # keeps it (then it is the solution with it); checked, else the box as braking.
            x = qpsolvers.solve_qp(np.eye(n), -u, G, bound, lb=lo, ub=hi, solver="daqp")
            if x is not None and np.all(np.isfinite(x)):
                x = x.tolist()
                if self._keeps_tracking_box(x):
                    return x
            bounds = self._tracking_bounds()
        if bounds is not None:
            # Braking: the cuts of this tick's braking boxes first (_within_braking_boxes);
            # tracking under noise, the tracking reserve's (_within_tracking_reserve).
            b_lo, b_hi = (np.array(b) for b in bounds)
            boxes = [(np.maximum(lo, b_lo), np.minimum(hi, b_hi)), (lo, hi),
                     (np.maximum(-self._a, b_lo), np.minimum(self._a, b_hi)), boxes[1]]
        for lb, ub in boxes:
            if np.any(lb > ub):
                continue
            x = qpsolvers.solve_qp(np.eye(n), -u, G, bound, lb=lb, ub=ub, solver="daqp")
            if x is not None and np.all(np.isfinite(x)):
                return x.tolist()
        # Nothing within the acceleration limits: the torque bounds alone.
        return np.linalg.solve(M, np.clip(M @ u + h, t_lo, t_hi) - h).tolist()


__all__ = ["BRAKE_HEADROOM", "COMMAND_MARGIN", "JointTorqueControl"]
