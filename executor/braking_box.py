"""The braking boxes of the joint control on the realistic plant: :class:`BrakingBoxes`.

While the brake runs with a disturbance observer (:meth:`executor.joint_control.
JointTorqueControl.braking`), every tick's commanded acceleration ``u`` is cut further, after
the acceleration, jerk and velocity boxes (docs/design.md, "Executor: brake"):

- a stop below the full limits: to the braking box narrowed by the observer's ``|z|`` on both
  sides, never below :data:`executor.brake.BRAKE_FLOOR` of the limits, so that what is sent,
  ``u + z``, stays in the box (:meth:`BrakingBoxes._within_sent_box`);
- under noise at the full limits: so that the acceleration the arm is predicted to do,
  ``u + z_next - w^``, stays in the box less a bound of the friction's deficit's distance from
  the one read at the estimate, never below :data:`executor.brake.BRAKE_FRACTION` of the limits
  (:meth:`BrakingBoxes._within_deficit_reserve`);
- noise-free, at any fraction: so that the acceleration the arm is predicted to do, from the
  deficit it met in the step just measured, stays within the braking box and the jerk box
  (:meth:`BrakingBoxes._within_predicted_box`);
- at any fraction: so that the change of the sent acceleration ``u + z`` stays within the jerk
  box less what the friction may change by between the two steps (under noise over the
  filter's velocity band; noise-free, after the prediction, at the known velocity;
  :meth:`BrakingBoxes._within_friction_reserve`, :mod:`executor.friction_reserve`); where a
  narrowed box and that interval do not meet, the command moves toward the box at the jerk
  limit.

While tracking under noise (settling, finishing), the last cut, with the friction feedforward's
change counted, behind a cheap test that decides where it can cut at all
(:meth:`BrakingBoxes._within_tracking_reserve`, :class:`executor.friction_reserve.
TrackingReserve`). The bounds these cuts amount to are kept for the torque QP of the same
tick, which intersects its acceleration box with them. A mixin of
:class:`executor.joint_control.JointTorqueControl`: it reads the control's boxes
(``_sent_box``, ``_floor``, ``_track``), its flags (``_narrowing``, ``_predicting``), its
``friction_reserve`` and ``_tracking``, its last command ``u``, sent acceleration ``sent`` and
feedforward ``_ff_prev``, its model and its observer's state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from executor.brake import BRAKE_FRACTION

#: Steps between the deficit last measured and the step a command acts in (the measured step,
#: then the interface's period of delay): how far the noise-free brake extrapolates it.
PREDICT_STEPS = 2


class BrakingBoxes:
    """The braking cuts of the module docstring (a mixin of the joint control)."""

    def _within_braking_boxes(self, u: list[float], dq: Sequence[float],
                              q: Sequence[float]) -> bool:
        """While braking with an observer: the cuts of :meth:`_within_sent_box` (a stop below
        the full limits; at the full limits under noise :meth:`_within_deficit_reserve`) and,
        noise-free, then :meth:`_within_predicted_box` (under noise
        :meth:`_within_friction_reserve`), on ``u`` (rad/s^2, in place) at the estimated state
        ``q``, ``dq`` (rad, rad/s); whether any was cut. The bounds of ``u`` they amount to
        are kept in ``_brake_bounds`` for the torque QP of the same tick, so that a torque or
        torque-rate cut does not undo them."""
        n = len(u)
        lo, hi = [-math.inf] * n, [math.inf] * n
        cut = self._narrowing and self._within_sent_box(u, lo, hi)
        if not self._narrowing and not self._predicting and self.friction_reserve is not None:
            cut = self._within_deficit_reserve(u, q, dq, lo, hi) or cut
        if self._predicting:
            w_now = self.observer.measured_deficit(dq)
            cut = self._within_predicted_box(u, w_now, lo, hi) or cut
            if w_now is not None and self._exact_reserve is not None:
                cut = self._within_friction_reserve(u, q, dq, lo, hi, w_now,
                                                    self._exact_reserve) or cut
        elif self.friction_reserve is not None:
            cut = self._within_friction_reserve(u, q, dq, lo, hi) or cut
        self._brake_bounds = (lo, hi)
        return cut

    def _within_friction_reserve(self, u: list[float], q: Sequence[float],
                                 dq: Sequence[float], lo: list[float], hi: list[float],
                                 deficit: Sequence[float] | None = None,
                                 reserve=None) -> bool:
        """While braking under noise: cut ``u`` (in place) so that the sent acceleration's
        change, ``u + z_next - c_prev``, stays within ``[-j dt + R-, j dt - R+]``, the kept
        jerk box less the friction's possible change between the step ``c_prev`` acts in and
        the next (:meth:`executor.friction_reserve.FrictionReserve.bounds` at the model's
        ``M(q)^-1``; its derivation in :mod:`executor.friction_reserve`); then the arm's jerk
        ``(c_k - c_{k-1}) - (w_{k+1} - w_k)`` keeps the box whatever the friction does.
        ``z_next`` is the observer's next estimate (its low-pass step on the filter's
        deficit, before its bound on ``M z``, which scales it back only where the compensating
        torque exceeds that bound), ``c_prev`` the last sent acceleration. Where that
        interval and the acceleration bounds (``[-a, a]`` and ``lo``, ``hi``) do not meet,
        the acceleration bound nearer is kept. Whether any was cut; the bounds on ``u`` are
        intersected into ``lo``, ``hi`` (rad/s^2)."""
        obs = self.observer
        beta = obs.smoothing
        reserve = self.friction_reserve if reserve is None else reserve
        deficit = obs.source.deficit if deficit is None else deficit
        r_minus, r_plus = reserve.bounds(
            self._inverse_inertia(q), dq, self.u, self.acceleration_margin, self._sent_box)
        # Below the full limits the box is narrowed (the stop's fraction, |z|): where it and
        # the jerk interval do not meet, the jerk limit is kept within the kept acceleration
        # limits, and the command approaches the narrowed box at the jerk limit.
        narrowed = self._narrowing
        cut = False
        for j, (x, a, (a_kept, jdt, _, _), zj, wj, cj, rm, rp) in enumerate(zip(
                u, self._sent_box, self._track[2], obs.z, deficit, self.sent,
                r_minus, r_plus, strict=True)):
            d = zj + beta * (wj - zj) - cj           # c_k - c_{k-1} = u_k + d
            cut = _cut_to_change(u, lo, hi, j, x, a, jdt, rm, rp, d,
                                 a_kept if narrowed else None) or cut
        return cut

    def _within_tracking_reserve(self, u: list[float], q: Sequence[float],
                                 dq: Sequence[float], ff) -> bool:
        """While tracking (settling, finishing) under noise: the cut of
        :meth:`_within_friction_reserve` on ``u`` (in place), with the friction feedforward's
        change counted in the sent acceleration: ``c_k - c_{k-1} + M^-1 (tau_ff,k -
        tau_ff,k-1)`` kept within ``[-j dt + R-, j dt - R+]`` (``ff``: this tick's
        feedforward, N m, or None).

        First the cheap tests (:class:`executor.friction_reserve.TrackingReserve`): where every
        joint's ``|c_k - c_{k-1}| <= j dt - R^ - F^`` (or the per-row bound in place of ``R^ +
        F^``), the exact cut would change nothing, and neither ``M^-1`` nor the exact bounds
        are computed; the torque QP then keeps that narrower box (:meth:`_tracking_bounds`).
        Else the exact bounds, in plain floats.
        Whether any was cut; the bounds on ``u`` are kept in ``_brake_bounds`` for the torque
        QP. Docs: docs/design.md, "The friction's jerk while tracking"."""
        tracking, previous, obs = self._tracking, self.u, self.observer
        beta = obs.smoothing
        # d_j: the sent change is u_j + d_j (the observer's next step less the last sent);
        # slack: the least room any joint's change leaves in its jerk box.
        d, rooms, slack = [], [], math.inf
        for x, (_, jdt, _, _), zj, wj, cj in zip(u, self._joints, obs.z, obs.source.deficit,
                                                 self.sent, strict=True):
            dj = zj + beta * (wj - zj) - cj
            d.append(dj)
            room = x + dj
            room = jdt - (room if room > 0.0 else -room)
            rooms.append(room)
            if not room >= slack:   # a NaN sets it too: then nothing passes the test
                slack = room
        change, fed = None, 0.0
        if ff is not None:
            ff = ff.tolist()
            if self._ff_prev is not None:
                change = [a - b for a, b in zip(ff, self._ff_prev, strict=True)]
                fed = tracking.feedforward_reach(change)
            self._ff_prev = ff
        # The law's peak slope on every joint first (no exp), then the band's slopes.
        reach = tracking.peak_reach(previous) + fed
        if reach <= slack:
            self._brake_bounds, self._tracking_box = None, (reach, d)
            return False
        slopes, reach = tracking.slopes(dq, previous)
        reach += fed
        if reach <= slack:
            self._brake_bounds, self._tracking_box = None, (reach, d)
            return False
        rows = tracking.row_reach(slopes, previous, change)
        if all(r <= room for r, room in zip(rows, rooms, strict=True)):
            self._brake_bounds, self._tracking_box = None, (rows, d)
            return False
        self._tracking_box = None
        data = getattr(self, "_minv_data", None)
        if data is None:
            data = self._minv_data = self.model.createData()
        minv = pin.computeMinverse(self.model, data, np.array(q)).tolist()
        r_minus, r_plus, offset = tracking.bounds(minv, slopes, previous, change)
        n = len(u)
        lo, hi = [-math.inf] * n, [math.inf] * n
        cut = False
        for j, (x, a, (_, jdt, _, _), dj, rm, rp, oj) in enumerate(zip(
                u, self.a_max, self._joints, d, r_minus, r_plus, offset, strict=True)):
            cut = _cut_to_change(u, lo, hi, j, x, a, jdt, rm, rp, dj + oj) or cut
        self._brake_bounds = (lo, hi)
        return cut

    def _keeps_tracking_box(self, x: Sequence[float]) -> bool:
        """Whether the command ``x`` (rad/s^2) keeps this tick's tracking reserve (the exact
        bounds, or the cheap test's box ``|x_j + d_j| <= j dt - r_j``, ``r_j`` the reach that
        passed it); True if none ran. For the torque QP's solution."""
        if self._brake_bounds is not None:
            lo, hi = self._brake_bounds
            return all(b <= v <= t for v, b, t in zip(x, lo, hi, strict=True))
        if self._tracking_box is None:
            return True
        reach, d = self._tracking_box
        if not isinstance(reach, list):
            reach = [reach] * len(d)
        return all(-jdt + r <= v + dj <= jdt - r for v, dj, (_, jdt, _, _), r in zip(
            x, d, self._joints, reach, strict=True))

    def _tracking_bounds(self) -> tuple | None:
        """The bounds on ``u`` (rad/s^2) this tick's cuts amount to, for the torque QP: the
        braking boxes', the exact tracking reserve's, or where the cheap test passed the box
        ``|u_j + d_j| <= j dt - r_j`` within ``[-a, a]`` (arrays); None if none ran."""
        if self._brake_bounds is not None or self._tracking_box is None:
            return self._brake_bounds
        reach, d = self._tracking_box
        reach, d = np.asarray(reach), np.array(d)
        return np.maximum(-self._a, reach - self._jdt - d), np.minimum(self._a,
                                                                       self._jdt - reach - d)

    def _within_deficit_reserve(self, u: list[float], q: Sequence[float],
                                dq: Sequence[float], lo: list[float], hi: list[float]) -> bool:
        """At the full limits under noise: cut ``u`` (in place) so that the acceleration the
        arm is predicted to do, ``u + z_next - w^`` (``w^`` the filter's deficit, ``z_next``
        the observer's next estimate, rad/s^2), stays within the box ``a`` less the bound
        ``B`` of the friction's deficit's distance from ``w^``
        (:meth:`executor.friction_reserve.FrictionReserve.deficit_bound`), never below
        :data:`executor.brake.BRAKE_FRACTION` of the limits: the friction's change the
        observer follows late is reserved, and the stop keeps at least the fraction the
        watchdog's reach is for. Where that interval and ``lo``, ``hi`` do not meet, the
        bound nearer is kept. Whether any was cut; the bounds are intersected into ``lo``,
        ``hi`` (rad/s^2). Docs: docs/design.md, "The full limits under noise"."""
        obs = self.observer
        beta = obs.smoothing
        bound = self.friction_reserve.deficit_bound(self._inverse_inertia(q), dq,
                                                    self._sent_box)
        cut = False
        for j, (x, a, limit, zj, wj, bj) in enumerate(zip(
                u, self._sent_box, self._limits_a.tolist(), obs.z, obs.source.deficit, bound,
                strict=True)):
            top = a - bj
            floor = BRAKE_FRACTION * limit
            if top < floor:
                top = floor if floor < a else a
            d = zj + beta * (wj - zj) - wj           # predicted acceleration = u + d
            low, high = -top - d, top - d
            bottom, top = max(lo[j], low), min(hi[j], high)
            if bottom > top:  # the reserve's interval beyond lo, hi: keep the bound nearer
                bottom = top = hi[j] if low > hi[j] else lo[j]
            cut = _cut_into(u, lo, hi, j, x, bottom, top) or cut
        return cut

    def _inverse_inertia(self, q: Sequence[float]) -> np.ndarray:
        """The model's ``M(q)^-1`` (1/(kg m^2)), symmetric (pinocchio fills the upper
        triangle; a data of its own, so that the control's is left as it was)."""
        data = getattr(self, "_minv_data", None)
        if data is None:
            data = self._minv_data = self.model.createData()
        m = pin.computeMinverse(self.model, data, np.asarray(q, dtype=float))
        return np.triu(m) + np.triu(m, 1).T

    def _within_sent_box(self, u: list[float], lo: list[float], hi: list[float]) -> bool:
        """While braking with an observer: cut ``u`` (in place) to the braking box narrowed by
        ``|z|`` on both sides, ``z`` the observer's estimate of the last tick, but never below
        :data:`executor.brake.BRAKE_FLOOR` of the limit (``floor``). Whether any was cut; the
        box is also narrowed into ``lo``, ``hi`` (in place, rad/s^2) for the torque QP."""
        cut = False
        for j, (x, a, zj, floor) in enumerate(zip(u, self._sent_box, self.observer.z,
                                                  self._floor, strict=True)):
            top = a - (zj if zj > 0.0 else -zj)
            if top < floor:
                top = floor
            lo[j], hi[j] = max(lo[j], -top), min(hi[j], top)
            if x > top:
                u[j], cut = top, True
            elif x < -top:
                u[j], cut = -top, True
        return cut

    def _within_predicted_box(self, u: list[float], w_now: list[float] | None,
                              lo: list[float], hi: list[float]) -> bool:
        """While braking, noise-free: cut ``u`` (in place) so that the acceleration the arm is
        predicted to do with it, ``p = u + z_k - w^``, stays within the braking box and moves
        by at most the jerk box from the previous prediction.

        ``w^`` is the deficit the arm met in the step just measured (what the observer reads,
        ``c_{k-2} - (dq_k - dq_{k-1}) / dt``, exact without noise), extrapolated linearly over
        the two steps until the command acts; ``z_k`` the observer's estimate it will send
        (its low-pass step, computed the same way). ``w_now`` is that reading (rad/s^2; the
        observer's ``measured_deficit``, None before it has one: nothing is cut). Whether any
        was cut; the bounds on ``u`` are also intersected into ``lo``, ``hi`` (replacing them
        where they would not meet)."""
        obs = self.observer
        if w_now is None:
            return False
        beta = obs.smoothing
        w_last = self._deficit if self._deficit is not None else w_now
        self._deficit = w_now
        cut = False
        for j, (x, a, (_, jdt, _, _), zj, wj, lj, pj) in enumerate(zip(
                u, self._sent_box, self._track[2], obs.z, w_now, w_last, self.u, strict=True)):
            slope = wj - lj
            z_next = zj + beta * (wj - zj)
            d = z_next - (wj + PREDICT_STEPS * slope)
            # The previous command's predicted acceleration, with what is known now of the
            # deficit it meets (one step less ahead).
            prev = pj + zj - (wj + (PREDICT_STEPS - 1) * slope)
            bottom, top = prev - jdt, prev + jdt
            if bottom < -a:
                bottom = -a
            if top > a:
                top = a
            if bottom > top:  # both cannot hold: keep the acceleration bound nearer
                bottom = top = a if prev > 0.0 else -a
            p = x + d
            if p > top:
                u[j], cut = top - d, True
            elif p < bottom:
                u[j], cut = bottom - d, True
            low, high = max(lo[j], bottom - d), min(hi[j], top - d)
            lo[j], hi[j] = (low, high) if low <= high else (bottom - d, top - d)
        return cut


__all__ = ["PREDICT_STEPS", "BrakingBoxes"]


def _cut_to_change(u: list[float], lo: list[float], hi: list[float], j: int, x: float,
                   a: float, jdt: float, rm: float, rp: float, d: float,
                   a_kept: float | None = None) -> bool:
    """Clip joint ``j``'s command ``x`` (= ``u[j]``, rad/s^2) so that the sent change ``x + d``
    lies within ``[-jdt + rm, jdt - rp]`` and ``x`` within ``[-a, a]`` and ``lo[j]``, ``hi[j]``;
    ``lo[j]``, ``hi[j]`` narrowed to the interval kept. Whether the command was cut.

    Where the two do not meet: the acceleration bound nearer, or, given the kept acceleration
    limit ``a_kept`` (the bounds being a narrower box), the end of the jerk interval nearer the
    bounds, within ``[-a_kept, a_kept]``: the command then moves toward the narrower box as
    fast as the jerk limit allows instead of jumping into it."""
    bottom, top = -jdt + rm - d, jdt - rp - d
    if bottom > top:  # the reserve never closes the box (tested); kept safe anyway
        bottom = top = 0.5 * (bottom + top)
    a_lo, a_hi = max(lo[j], -a), min(hi[j], a)
    if top < a_lo:
        bottom = top = a_lo if a_kept is None else max(top, -a_kept)
    elif bottom > a_hi:
        bottom = top = a_hi if a_kept is None else min(bottom, a_kept)
    else:
        bottom, top = max(bottom, a_lo), min(top, a_hi)
    return _cut_into(u, lo, hi, j, x, bottom, top)


def _cut_into(u: list[float], lo: list[float], hi: list[float], j: int, x: float,
              bottom: float, top: float) -> bool:
    """Clip joint ``j``'s command ``x`` (= ``u[j]``) into ``[bottom, top]`` in place and narrow
    ``lo[j]``, ``hi[j]`` to that interval (rad/s^2); whether the command was cut."""
    lo[j], hi[j] = bottom, top
    if x > top:
        u[j] = top
        return True
    if x < bottom:
        u[j] = bottom
        return True
    return False
