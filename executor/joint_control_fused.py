"""The joint control's per-tick fast path: :class:`JointTorqueControl` with fewer conversions.

:class:`FusedJointTorqueControl` computes what :meth:`JointTorqueControl.command` computes
(tests/test_joint_control_fused.py holds every output and the state after each tick equal on
random ticks through every limit, and whole panda runs with and without encoder noise equal in
every log array), with the work per tick cut where it was measured (docs/design.md,
"Executor: the realistic plant", "Cost"):

* the observer's bound takes the compensating torque ``M(q) z`` from one RNEA of a copy of
  the model without gravity, at zero velocity and the acceleration ``z`` (RNEA is linear in
  the acceleration: that is ``M(q) z`` exactly, in exact arithmetic), instead of the mass
  matrix (crba), its symmetrization and a matrix product: one call instead of three, about
  10 µs per tick in the loop. The sum is taken in another order, so ``M z`` differs from the
  plain class's by rounding (measured below 3e-15 relative); it only decides whether the
  bound binds and, when it does, the factor ``z`` is scaled back by. Ticks at which the bound
  does not bind are bit-identical; after it binds, the results agree to 1e-13 relative
  (1e-8 on ticks that also solve the torque QP, whose solution moves with ``M``'s
  conditioning; tested), and whole runs in which it never binds stay bit-identical;
* the mass matrix, where the torque QP needs it (:meth:`JointTorqueControl._within_torque`,
  only on ticks the torque limits cut), is symmetrized in crba's own result (a fresh array:
  not copied again) by a flat gather of its upper triangle into the lower one (index arrays
  made once) instead of a two-dimensional fancy index;
* the observer's estimate, its bound (the largest ``|(M z)_j| / d_max_j`` by :func:`max`
  over ``map``, no generator), ``u + z`` (on floats, as the plain class sums it; one array
  for RNEA) and the record of the sent acceleration run inline in
  :meth:`~FusedJointTorqueControl.command` on the observer's state, without the copies of
  the list the plain methods make;
* the torque box (with the rate limit, the limits' negatives made once) and the clip of the
  torque to it are one loop, which also notes whether the clip cut anything: the torque QP
  (:meth:`JointTorqueControl._within_torque`, shared) runs only on such ticks, as before.

The plain class stays the reference: but for ``M z`` above, the fused one changes nothing but
where the arithmetic is done, and every float operation is the same one on the same operands.
The model is read at construction (its gravity-free copy): build a new control for another.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from operator import truediv

import numpy as np
import pinocchio as pin

from executor.joint_control import JointTorqueControl
from executor.plant_friction import GazFriction

_array = np.array
_rnea = pin.rnea
_crba = pin.crba
_exp = np.exp
_isfinite = math.isfinite


class FusedJointTorqueControl(JointTorqueControl):
    """:class:`executor.joint_control.JointTorqueControl` with the per-tick fast path of the
    module docstring; same parameters, attributes and results."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        n = self.model.nv
        rows, cols = np.tril_indices(n, -1)
        # Flat positions of the lower triangle and of its mirror in the upper one (C order).
        self._lower_flat = rows * n + cols
        self._upper_flat = cols * n + rows
        self._neg_tau_max = [-x for x in self.tau_max]
        # Gaz et al.'s law per joint (A, phi, -alpha, offset), for the feedforward on floats
        # around numpy's exp (module docstring); another friction class keeps its own torque.
        self._gaz = None
        if type(self.friction) is GazFriction:
            a, phi, alpha, offset = self.friction.per_joint()
            self._gaz = tuple(zip(a, phi, [-x for x in alpha], offset, strict=True))
        if self.observer is not None:
            # M(q) z = RNEA(q, 0, z) without gravity (module docstring).
            inertial = self.model.copy()
            inertial.gravity = pin.Motion.Zero()
            self._inertial, self._inertial_data = inertial, inertial.createData()
            self._at_rest = np.zeros(n)

    def command(self, q: Sequence[float], dq: Sequence[float], q_ref: Sequence[float],
                dq_ref: Sequence[float], dq_next: Sequence[float]
                ) -> tuple[list[float], list[float], list[float], bool]:
        """:meth:`executor.joint_control.JointTorqueControl.command`: bit for bit, but where
        the observer's bound binds (module docstring)."""
        ff = ff_arr = None
        if self._ff_held is not None:  # braking: held (JointTorqueControl.braking)
            ff_arr = self._ff_held
            ff = ff_arr.tolist()
        elif self._gaz is not None:
            ff = self._feedforward(dq_next)
            # Only the tracking reserve (under noise) reads it on every tick, as an array.
            if self._tracking is not None and self._sent_box is None:
                ff_arr = _array(ff)
        elif self.friction is not None:
            ff_arr = self.friction.torque(dq_next)
            ff = ff_arr.tolist()
        self._ff_last = ff
        u, previous, limited = self._limited_acceleration(q, dq, q_ref, dq_ref, dq_next, ff_arr)
        q_arr, dq_arr = _array(q), _array(dq)
        observer = self.observer
        M = None  # with an observer, made by the torque QP if it runs (module docstring)
        if observer is None:
            z = None
            c = u
            tau_arr = _rnea(self.model, self.data, q_arr, dq_arr, _array(c))
        else:
            # The observer's update (AccelerationObserver.update) on its state, inline: a
            # method call here measured at 1-6 us of the loop's tick.
            history = observer._sent
            source = observer.source
            if source is not None or (observer._dq is not None
                                      and len(history) == history.maxlen):
                beta = observer._beta
                if source is not None:
                    z = [zj + beta * (wj - zj) for zj, wj in zip(observer.z, source.deficit,
                                                                 strict=False)]
                else:
                    inv_dt = 1.0 / observer.dt
                    z = [zj + beta * (cj - (vj - pj) * inv_dt - zj)
                         for zj, cj, vj, pj in zip(observer.z, history[0], dq, observer._dq,
                                                   strict=False)]
                # The bound on M(q) z from RNEA; the plain bound's max over the same ratios,
                # in the same order, without a generator frame per element.
                torque = _rnea(self._inertial, self._inertial_data, q_arr, self._at_rest,
                               _array(z)).tolist()
                excess = max(map(truediv, map(abs, torque), observer.d_max))
                if excess > 1.0:
                    z = [zj / excess for zj in z]
                    observer.n_bounded += 1
                observer.z = z
            else:
                z = observer.z
            observer._dq = dq
            # u + z on floats (the plain class's sums), one array for RNEA.
            c = [a + b for a, b in zip(u, z, strict=False)]
            tau_arr = _rnea(self.model, self.data, q_arr, dq_arr, _array(c))
        tau_cmd = tau_arr.tolist()
        if ff is not None:  # tau + ff on floats, the sums numpy's + makes
            tau_cmd = [a + b for a, b in zip(tau_cmd, ff, strict=False)]
        tau, cut = self._clip_torque(tau_cmd)
        if cut and all(map(_isfinite, tau_cmd)):
            t_lo, t_hi = self._torque_box()
            u = self.u = self._within_torque(q_arr, dq_arr, _array(u), _array(previous),
                                             0.0 if ff is None else _array(ff), t_lo, t_hi,
                                             z, M)
            c = u if z is None else [a + b for a, b in zip(u, z, strict=False)]
            tau_cmd = _rnea(self.model, self.data, q_arr, dq_arr, _array(c)).tolist()
            if ff is not None:
                tau_cmd = [a + b for a, b in zip(tau_cmd, ff, strict=False)]
            tau = self._clip_torque(tau_cmd)[0]
            limited = True
            self.n_torque_limited += 1
        self.sent = c
        if observer is not None:
            # c is a fresh list nothing mutates: recorded as it is (the plain class copies it).
            observer._sent.append(c)
        # A finite sum means finite elements; only a non-finite one needs the element test.
        if self._dtau is not None and (_isfinite(sum(tau)) or all(map(_isfinite, tau))):
            self._tau_prev = tau
        self.n_limited += limited
        return u, tau_cmd, tau, limited

    def _feedforward(self, dq_next: Sequence[float]) -> list[float]:
        """:meth:`executor.plant_friction.GazFriction.torque` at ``dq_next`` (N m), bit for
        bit: the same operations on floats around numpy's exp of the seven exponents (numpy's
        exp, not :func:`math.exp`, whose last bit may differ)."""
        gaz = self._gaz
        e = _exp(_array([na * (v + p) for v, (_, p, na, _) in zip(dq_next, gaz, strict=False)]))
        return [a / (1.0 + x) - o for x, (a, _, _, o) in zip(e.tolist(), gaz, strict=False)]

    def _inertia(self, q: np.ndarray) -> np.ndarray:
        """``M(q)`` (kg m^2), symmetric: the upper triangle crba fills, mirrored by a flat
        gather (the same values as the plain class's). crba returns a fresh array (a copy of
        ``data.M``; tested): no second copy."""
        M = _crba(self.model, self.data, q)
        flat = M.reshape(-1)
        flat[self._lower_flat] = flat[self._upper_flat]
        return M

    def _clip_torque(self, tau_cmd: list[float]) -> tuple[list[float], bool]:
        """``tau_cmd`` clipped to this tick's torque box (:meth:`_torque_box`, fused) and
        whether any element was cut."""
        cut = False
        tau = []
        append = tau.append
        prev = self._tau_prev
        if self._dtau is None or prev is None:
            for x, lo, hi in zip(tau_cmd, self._neg_tau_max, self.tau_max, strict=False):
                if x < lo:
                    x, cut = lo, True
                elif x > hi:
                    x, cut = hi, True
                append(x)
            return tau, cut
        d = self._dtau
        for x, nm, m, p in zip(tau_cmd, self._neg_tau_max, self.tau_max, prev,
                                 strict=False):
            # max(-m, p - d) and min(m, p + d), as the plain box computes them.
            lo, hi = p - d, p + d
            if not lo > nm:
                lo = nm
            if not hi < m:
                hi = m
            if x < lo:
                x, cut = lo, True
            elif x > hi:
                x, cut = hi, True
            append(x)
        return tau, cut


__all__ = ["FusedJointTorqueControl"]
