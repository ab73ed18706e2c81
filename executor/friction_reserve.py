"""The friction's change between two steps, reserved in the braking jerk box under noise.

The arm does ``a = c - w`` in a step: ``c`` the sent acceleration (``u + z``) acting in it,
``w`` the deficit, of which the joint friction ``M^-1 tau_f(dq)`` is the part that changes
fast (Gaz et al.'s law, :mod:`executor.plant_friction`, steep at rest: joint 7's slope over
its effective inertia reaches ~290 1/s). Its jerk between the step ``c_{k-1}`` acts in and
the next one is, per joint ``j`` (rad/s^2 per tick)::

    (a_{k+1} - a_k)_j = (c_k - c_{k-1})_j - (w_{k+1} - w_k)_j
    (w_{k+1} - w_k)_j = sum_i (M^-1)_ji (tau_f,i(v_i + a_i dt) - tau_f,i(v_i))
                      = dt sum_i (M^-1)_ji s_i(xi_i) a_i        (mean value theorem)

``a_i`` the acceleration of the step ``c_{k-1}`` acts in (rad/s^2), ``s_i = dtau_f,i/ddq >=
0`` the law's slope (N m s/rad: the law is increasing) at some ``xi_i`` within that step's
velocities. Sign convention: ``w`` is what the arm falls short of, so a positive change of
``w`` pushes the executed jerk negative. With ``s_i`` in ``[0, s^_i]`` and ``a_i`` in
``[u_i - m, u_i + m]`` (``u`` the previous command, ``m`` the observer's noise margin on the
acceleration), the change lies in ``[-R+_j, R-_j]``::

    R-_j = dt sum_i s^_i max(0, (M^-1)_ji (u_i - m), (M^-1)_ji (u_i + m))
    R+_j = -dt sum_i s^_i min(0, (M^-1)_ji (u_i - m), (M^-1)_ji (u_i + m))

so ``c_k - c_{k-1}`` kept within ``[-j dt + R-, j dt - R+]`` keeps the executed jerk within
``+-j`` whatever the friction does (:meth:`executor.braking_box.BrakingBoxes.
_within_friction_reserve`). On the joint itself (``(M^-1)_jj > 0``) the friction is a damper:
it reduces ``|a_j|``, so only the side of the box that reduces ``|a_j|`` is narrowed, by
``dt (M^-1)_jj s^_j |a_j|``. ``s^_i`` is the law's largest slope over the velocities the joint
may have: the filter's estimate ``+- k sigma_v`` (its stationary velocity error,
:func:`executor.noise_margin.velocity_noise_std`) widened by ``PREDICT_STEPS dt`` at the
braking box's acceleration (the steps until the command acts). The slope is unimodal (largest
at ``dq = -phi``, ``A alpha / 4``), so that maximum is the slope at the band's point nearest
``-phi``; at speed it vanishes and the box is the plain one. Docs: docs/design.md, "Executor:
brake", "The friction's jerk at rest".

On tracking ticks (settling and finishing too) the same box holds, with the friction
feedforward's change counted in the sent acceleration: the torque sent is ``RNEA(q, dq, c) +
tau_ff``, so the arm does ``c + M^-1 tau_ff - w`` and its jerk is ``(c_k - c_{k-1}) + M^-1
(tau_ff,k - tau_ff,k-1) - (w_{k+1} - w_k)``; the feedforward's change (N m) is known before
the command is chosen. :class:`TrackingReserve` computes it in plain floats, behind a test
that needs no ``M^-1``: with ``K_i >= max_j |(M^-1)_ji|`` over the joint space, every row of
the bounds is at most ``R^ = dt sum_i K_i s^_i (|u_i| + m)`` and of the feedforward's part
``F^ = sum_i K_i |df_i|``, so where each joint's ``|c_k - c_{k-1}|`` is within ``j dt - R^ -
F^`` the exact cut would leave the command as it is, and nothing more runs (docs/design.md,
"The friction's jerk while tracking").
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from executor.braking_box import PREDICT_STEPS
from executor.noise_margin import MARGIN_SIGMAS, velocity_noise_std
from executor.plant_friction import GazFriction


def law_slope_bound(friction: GazFriction, low: Sequence[float], high: Sequence[float]
                    ) -> list[float]:
    """The law's largest slope ``dtau_f/ddq`` over ``[low_j, high_j]`` per joint (N m s/rad).

    ``tau_f = A sigma(alpha (dq + phi)) - const`` with the logistic ``sigma``: its slope
    ``A alpha sigma (1 - sigma)`` rises to ``A alpha / 4`` at ``dq = -phi`` and falls on
    either side, so the maximum over an interval is at its point nearest ``-phi``.
    """
    out = []
    for lo, hi, a, phi, alpha in zip(low, high, friction._a_list, friction._phi_list,
                                     friction._alpha_list, strict=True):
        v = min(max(-phi, lo), hi)
        x = alpha * (v + phi)
        # sigma (1 - sigma) = e^-|x| / (1 + e^-|x|)^2: no overflow at large |x|.
        e = math.exp(-abs(x))
        out.append(a * alpha * e / (1.0 + e) ** 2)
    return out


class FrictionReserve:
    """The bounds ``R-``, ``R+`` of the module docstring for the braking jerk box.

    Parameters
    ----------
    friction : GazFriction
        The law the controller knows (the filter's, unscaled).
    velocity_std : float
        The filter's stationary velocity error std ``sigma_v`` (rad/s), >= 0.
    sigmas : float
        ``k``: how many ``sigma_v`` the velocity band spans on either side of the estimate.
    dt : float
        Control period (s).
    """

    def __init__(self, friction: GazFriction, velocity_std: float, sigmas: float,
                 dt: float) -> None:
        if not (velocity_std >= 0 and sigmas >= 0 and dt > 0):
            raise ValueError(f"need velocity_std >= 0, sigmas >= 0 and dt > 0, got "
                             f"{velocity_std}, {sigmas}, {dt}")
        self.friction, self.dt = friction, float(dt)
        self.band = float(sigmas) * float(velocity_std)

    def bounds(self, inverse_inertia: np.ndarray, dq: Sequence[float], u: Sequence[float],
               margin: float, a_box: Sequence[float]) -> tuple[list[float], list[float]]:
        """``(R-, R+)`` per joint (rad/s^2 per tick, both >= 0).

        Parameters
        ----------
        inverse_inertia : numpy.ndarray, shape (n, n)
            The model's ``M(q)^-1`` (1/(kg m^2)), symmetric.
        dq : sequence of float
            The filter's velocity (rad/s).
        u : sequence of float
            The previous command (rad/s^2): the acceleration of the step it acts in, up to
            ``margin`` (rad/s^2, >= 0).
        a_box : sequence of float
            The braking box's acceleration bound per joint (rad/s^2): how fast the velocity
            may move over the steps until the command acts.
        """
        slope = self._slopes(dq, a_box)
        u = np.asarray(u, dtype=float)
        # Per (j, i): the two ends of (M^-1)_ji s^_i a_i over a_i in [u_i - m, u_i + m].
        ends_lo = inverse_inertia * (slope * (u - margin))
        ends_hi = inverse_inertia * (slope * (u + margin))
        dt = self.dt
        r_minus = dt * np.maximum(0.0, np.maximum(ends_lo, ends_hi)).sum(axis=1)
        r_plus = -dt * np.minimum(0.0, np.minimum(ends_lo, ends_hi)).sum(axis=1)
        return r_minus.tolist(), r_plus.tolist()


    def _slopes(self, dq: Sequence[float], a_box: Sequence[float]) -> np.ndarray:
        """``s^_i`` (N m s/rad): the law's largest slope over ``dq_i +- (band + PREDICT_STEPS
        dt a_i)``."""
        reach = PREDICT_STEPS * self.dt
        band = self.band
        low = [v - band - reach * a for v, a in zip(dq, a_box, strict=True)]
        high = [v + band + reach * a for v, a in zip(dq, a_box, strict=True)]
        return np.array(law_slope_bound(self.friction, low, high))

    def deficit_bound(self, inverse_inertia: np.ndarray, dq: Sequence[float],
                      a_box: Sequence[float]) -> list[float]:
        """How far the friction's deficit in the step a command acts in may lie from the one
        read at the estimate, per joint (rad/s^2):

        ``B_j = sum_i |(M^-1)_ji| s^_i (k sigma_v + PREDICT_STEPS dt a_i)``

        (mean value theorem: the true velocity lies within ``k sigma_v`` of the estimate and
        moves by at most ``PREDICT_STEPS dt a_i`` until the command acts; ``s^_i`` the law's
        largest slope over that band). Reserved by the brake at the full limits
        (:meth:`executor.braking_box.BrakingBoxes._within_deficit_reserve`).

        Parameters
        ----------
        inverse_inertia : numpy.ndarray, shape (n, n)
            The model's ``M(q)^-1`` (1/(kg m^2)).
        dq : sequence of float
            The filter's velocity (rad/s).
        a_box : sequence of float
            The braking box's acceleration bound per joint (rad/s^2).
        """
        slope = self._slopes(dq, a_box)
        spread = self.band + PREDICT_STEPS * self.dt * np.asarray(a_box, dtype=float)
        return (np.abs(inverse_inertia) @ (slope * spread)).tolist()


#: A bound ``K_ji`` of ``|(M(q)^-1)_ji|`` over the joint limits of the Panda model (1/(kg
#: m^2)): twice the largest over 20000 uniform configurations, rounded up to two digits
#: (tests/test_friction_reserve.py samples others). With it the tracking reserve bounds its
#: bounds without ``M^-1``.
INVERSE_INERTIA_BOUND = (
    (54.0, 3.3, 63.0, 16.0, 29.0, 16.0, 13.0),
    (3.3, 5.0, 13.0, 8.0, 14.0, 8.5, 7.3),
    (63.0, 13.0, 120.0, 21.0, 71.0, 30.0, 27.0),
    (16.0, 8.0, 21.0, 21.0, 24.0, 24.0, 20.0),
    (29.0, 14.0, 71.0, 24.0, 170.0, 37.0, 120.0),
    (16.0, 8.5, 30.0, 24.0, 37.0, 87.0, 28.0),
    (13.0, 7.3, 27.0, 20.0, 120.0, 28.0, 410.0),
)


def inverse_inertia_bound(model) -> list[list[float]]:
    """``K_ji >= |(M(q)^-1)_ji|`` over the joint space for a Pinocchio ``model`` of the Panda
    (1/(kg m^2)).

    example-robot-data's arm: :data:`INVERSE_INERTIA_BOUND`. That arm with bodies added (a
    known payload, :func:`executor.plants.controller_model`, the arm's inertials kept): its
    mass matrix is ``M + dM`` with ``dM`` positive semidefinite, so ``(M + dM)^-1 <= M^-1``
    and its diagonal stays within the table's, and ``|(A)_ji| <= sqrt(A_jj A_ii)`` for a
    positive definite ``A`` gives the rows ``sqrt(K_jj K_ii)``. Told apart by the total mass
    (kg); a lighter model has no bound here (ValueError).
    """
    mass, nominal = pin.computeTotalMass(model), _nominal_mass()
    table = [list(row) for row in INVERSE_INERTIA_BOUND]
    if abs(mass - nominal) <= 1e-9 * nominal:
        return table
    if mass > nominal:
        return [[math.sqrt(kj[j] * table[i][i]) for i in range(len(table))]
                for j, kj in enumerate(table)]
    raise ValueError(f"no inverse-inertia bound for a model of {mass:.4f} kg, lighter than "
                     f"the Panda's {nominal:.4f} kg")


@functools.cache
def _nominal_mass() -> float:
    from controllers.panda import PandaModel  # the arm the table was sampled on

    return float(pin.computeTotalMass(PandaModel().model))


class TrackingReserve:
    """:class:`FrictionReserve`'s bounds on tracking ticks, in plain floats, and a bound of
    them that needs no ``M^-1`` (docs/design.md, "The friction's jerk while tracking").

    With ``K_ji >= |(M^-1)_ji|`` (:data:`INVERSE_INERTIA_BOUND`), row ``j`` of ``R-``,
    ``R+`` (module docstring) is at most ``dt sum_i K_ji s^_i (|u_i| + m)`` and of the sent
    acceleration's part from the friction feedforward's change, ``M^-1 df`` (``df_i =
    tau_ff,i,k - tau_ff,i,k-1``, N m), at most ``sum_i K_ji |df_i|`` (rad/s^2 per tick): where
    the command keeps the box narrowed by their sum on joint ``j``, the exact box would not cut
    it. Three such tests, each dearer and tighter: with ``K_i = max_j K_ji`` the same on every
    joint, ``R^ = dt sum_i K_i s^_i (|u_i| + m)`` and ``F^ = sum_i K_i |df_i|``, first at the
    law's peak slope (:meth:`peak_reach`, no ``exp``), then at ``s^_i``, the law's largest
    slope over ``dq_i +- (k sigma_v + PREDICT_STEPS dt a_i)`` (``a_i`` the tracking box, one
    ``exp`` per joint; :meth:`slopes`); then per row (:meth:`row_reach`).

    Parameters
    ----------
    reserve : FrictionReserve
        The law, the band and ``dt``.
    a_box : sequence of float
        The tracking box's acceleration bound per joint (rad/s^2).
    margin : float
        ``m``: the noise margin on the acceleration (rad/s^2), >= 0.
    bound : sequence of sequence of float, optional
        ``K`` (1/(kg m^2)), :func:`inverse_inertia_bound` of the controller's model; default
        :data:`INVERSE_INERTIA_BOUND`.
    """

    def __init__(self, reserve: FrictionReserve, a_box: Sequence[float],
                 margin: float, bound: Sequence[Sequence[float]] | None = None) -> None:
        law, dt = reserve.friction, reserve.dt
        self.dt, self.margin = dt, float(margin)
        n = len(a_box)
        table = INVERSE_INERTIA_BOUND if bound is None else bound
        self._rows = [[float(k) for k in row[:n]] for row in table[:n]]
        self.bound = [max(col) for col in zip(*self._rows, strict=True)]
        # Per joint: (-phi, half width of the band, alpha, A alpha / 4, dt K).
        self._joints = [(-p, reserve.band + PREDICT_STEPS * dt * a, al, 0.25 * a_ * al, dt * k)
                        for p, a, al, a_, k in zip(law._phi_list, a_box, law._alpha_list,
                                                   law._a_list, self.bound, strict=True)]
        self._peak = [j[3] * j[4] for j in self._joints]   # dt K_i A_i alpha_i / 4

    def slopes(self, dq: Sequence[float], u: Sequence[float]) -> tuple[list[float], float]:
        """``(s^, R^)``: the slope bounds (N m s/rad; equal to :func:`law_slope_bound` over
        the band, tested) at the filter's velocity ``dq`` (rad/s) and ``R^`` (rad/s^2 per
        tick) at the previous command ``u`` (rad/s^2). One loop: it runs on every tick."""
        out = []
        append, exp = out.append, math.exp
        m, reach = self.margin, 0.0
        for v, x, (centre, half, alpha, peak, dtk) in zip(dq, u, self._joints, strict=True):
            gap = v - centre
            gap = (gap if gap > 0.0 else -gap) - half
            if gap > 0.0:
                # 4 sigma (1 - sigma) at alpha gap from the peak: 4 e / (1 + e)^2, e = exp(-x).
                e = exp(-alpha * gap)
                s = 4.0 * peak * e / ((1.0 + e) * (1.0 + e))
            else:
                s = peak
            append(s)
            reach += dtk * s * ((x if x > 0.0 else -x) + m)
        return out, reach

    def peak_reach(self, u: Sequence[float]) -> float:
        """``R^`` with every joint at the law's peak slope ``A alpha / 4`` (rad/s^2 per tick):
        a bound of :meth:`slopes`' without an ``exp``, tried first."""
        m = self.margin
        return sum(k * ((x if x > 0.0 else -x) + m) for k, x in zip(self._peak, u, strict=True))

    def row_reach(self, slopes: Sequence[float], u: Sequence[float],
                  change: Sequence[float] | None) -> list[float]:
        """Per joint ``j``, ``dt sum_i K_ji s^_i (|u_i| + m) + sum_i K_ji |df_i|`` (rad/s^2 per
        tick; ``change`` ``df`` in N m, None: no feedforward)."""
        dt, m = self.dt, self.margin
        weight = [dt * s * ((x if x > 0.0 else -x) + m) for s, x in zip(slopes, u, strict=True)]
        if change is not None:
            weight = [w + (d if d > 0.0 else -d) for w, d in zip(weight, change, strict=True)]
        return [sum(k * w for k, w in zip(row, weight, strict=True)) for row in self._rows]

    def feedforward_reach(self, change: Sequence[float]) -> float:
        """``F^`` (rad/s^2 per tick) of the feedforward's change ``df`` (N m)."""
        return sum(k * (d if d > 0.0 else -d) for k, d in zip(self.bound, change, strict=True))

    def bounds(self, minv: list[list[float]], slopes: Sequence[float], u: Sequence[float],
               change: Sequence[float] | None) -> tuple[list[float], list[float], list[float]]:
        """``(R-, R+, M^-1 df)`` per joint (rad/s^2 per tick): :meth:`FrictionReserve.bounds`
        in plain floats (equal to it, tested) and the feedforward's change (zeros for
        ``change`` None).

        ``minv`` is ``M(q)^-1`` (1/(kg m^2)) as nested lists, only its upper triangle read
        (pinocchio's ``computeMinverse`` fills that one).
        """
        n = len(u)
        r_minus, r_plus, offset = [0.0] * n, [0.0] * n, [0.0] * n
        dt, m = self.dt, self.margin
        for i, s in enumerate(slopes):
            lo_a, hi_a = s * (u[i] - m), s * (u[i] + m)   # s >= 0: lo_a <= hi_a
            d = 0.0 if change is None else change[i]
            for j in range(n):
                mji = minv[j][i] if j <= i else minv[i][j]
                if mji >= 0.0:
                    top, bottom = mji * hi_a, mji * lo_a
                else:
                    top, bottom = mji * lo_a, mji * hi_a
                if top > 0.0:
                    r_minus[j] += dt * top
                if bottom < 0.0:
                    r_plus[j] -= dt * bottom
                offset[j] += mji * d
        return r_minus, r_plus, offset


def friction_reserve_for(source, dt: float) -> FrictionReserve | None:
    """The reserve for an observer's ``source`` (:class:`executor.deficit_sensing.
    DeficitSensing`: its law and its filter's stationary velocity error over ``dt`` (s), at
    :data:`executor.noise_margin.MARGIN_SIGMAS`); None without one (noise-free sensing, or
    an observer differencing the velocity)."""
    estimator = getattr(source, "estimator", None)
    if estimator is None or len(getattr(estimator, "gain", ())) != 3:
        return None
    std = velocity_noise_std(estimator.noise_std, estimator.gain, dt)
    return FrictionReserve(source.friction, std, MARGIN_SIGMAS, dt)


__all__ = ["INVERSE_INERTIA_BOUND", "FrictionReserve", "TrackingReserve",
           "friction_reserve_for", "inverse_inertia_bound", "law_slope_bound"]
