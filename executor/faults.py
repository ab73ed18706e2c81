"""What stops the arm: the per-tick watchdog and the mapping of errors to faults.

A fault is a result, not an exception: the loop raises :class:`Fault` only internally, brakes
the arm and reports the fault's kind (one of :data:`executor.status.FAULTS`) as the run's
status. The watchdog sees what the controller sees (the estimated state), so measurement noise
alone does not trip it; under noise its stop check is on the worst true state within three of
the estimate's error stds (:class:`Watchdog`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from controllers.errors import InvalidConfigurationError, QPError, QPInfeasibleError
from controllers.panda_description import PandaLimits
from executor.errors import ExecutorError, ShapingError
from executor.noise_margin import MARGIN_SIGMAS
from executor.status import FAULTS, INTERRUPTED


class Fault(ExecutorError):
    """What made the loop stop the arm; returned in results, raised only inside the loop.

    Attributes
    ----------
    kind : str
        One of :data:`executor.status.FAULTS`, or ``"interrupted"``.
    message : str
        What happened and the numbers behind it.
    tick : int
        Control tick at which it was detected.
    detail : dict
        Machine-readable facts (the joint, the link and body of a contact, ...).
    """

    def __init__(self, kind: str, message: str, tick: int, detail: dict | None = None) -> None:
        super().__init__(message)
        if kind not in FAULTS and kind != INTERRUPTED:
            raise ValueError(f"unknown fault kind {kind!r}")
        self.kind, self.message, self.tick = kind, message, tick
        self.detail = {} if detail is None else dict(detail)

    def __reduce__(self) -> tuple:
        # Exception pickling calls the class with ``args`` (the message only); a fault raised in
        # the reference worker process crosses a pipe (executor.reference_pipelined).
        return type(self), (self.kind, self.message, self.tick, self.detail), self.__dict__


class Watchdog:
    """Faults visible in the state the controller knows after a step (checked every tick).

    ``unreachable``: the TCP is further than ``max_tracking_error_m`` from the shaped
    reference. ``joint_limit``: a joint moving toward a position limit could not be stopped
    before it by the brake (docs/design.md, "Executor: brake"), which decelerates at
    ``a_b = f a_max`` under the jerk limit ``f j_max`` (``f`` = ``brake_fraction``). The stop
    distance is bounded by one period of detection latency, the ramp of the acceleration from
    its worst value ``+a_max`` to ``-a_b`` (``t_r = (1 + f) a_max / (f j_max)``, over which the
    speed can still grow by ``a_max t_r``), then full deceleration:

    ``d(v) = |v| dt + |v| t_r + (|v| + a_max t_r)^2 / (2 a_b)``
    ``     = v^2 / (2 a_b) + |v| (dt + t_r + a_max t_r / a_b) + a_max^2 t_r^2 / (2 a_b)``.

    A fault is raised when ``q + sign(v) d(v)`` lies beyond a limit, so that from every state
    the watchdog passes the brake stops inside the limits at its fraction of them.

    Under encoder noise ``q``, ``v`` are the filter's estimate, and the true state may lie
    ``k sigma_q`` (rad) and ``k sigma_v`` (rad/s) from it (``k`` = ``sigmas``, the filter's
    stationary error stds, :func:`executor.noise_margin.estimate_noise_std`). The check is then
    on the worst true state toward either limit: with ``s(x) = x |x| / (2 a_b) + x (dt + t_r +
    a_max t_r / a_b)`` (increasing, ``sign(x) d(|x|)`` less the constant), a fault when

    ``q + k sigma_q + s(v + k sigma_v) > q_max - a_max^2 t_r^2 / (2 a_b)`` or
    ``q - k sigma_q + s(v - k sigma_v) < q_min + a_max^2 t_r^2 / (2 a_b)``,

    toward the limit the joint moves to ``q + sign(v) (k sigma_q + d(|v| + k sigma_v))``. With
    both stds 0 it is the noise-free check, the same operations (docs/design.md, "Executor:
    brake", "The full limits under noise").

    Parameters
    ----------
    limits : PandaLimits
    max_tracking_error_m : float
        Threshold of ``unreachable`` (m).
    dt : float
        Control period (s).
    brake_fraction : float
        The brake's fraction ``f`` of the acceleration and jerk limits, in (0, 1].
    position_std, velocity_std : float
        The estimate's error stds ``sigma_q`` (rad) and ``sigma_v`` (rad/s), >= 0; 0 for
        noise-free sensing.
    sigmas : float
        ``k``, how many stds the true state may lie from the estimate.
    """

    def __init__(self, limits: PandaLimits, max_tracking_error_m: float, dt: float,
                 brake_fraction: float = 1.0, position_std: float = 0.0,
                 velocity_std: float = 0.0, sigmas: float = MARGIN_SIGMAS) -> None:
        if not (position_std >= 0 and velocity_std >= 0 and sigmas >= 0):
            raise ValueError(f"need position_std, velocity_std, sigmas >= 0, got "
                             f"{position_std}, {velocity_std}, {sigmas}")
        self._mq, self._mv = sigmas * position_std, sigmas * velocity_std
        self._widened = self._mq > 0.0 or self._mv > 0.0
        self.limits = limits
        self.max_error = max_tracking_error_m
        self.max_error_sq = max_tracking_error_m**2
        f, a = brake_fraction, limits.a_max
        a_b = f * a
        t_r = (1.0 + f) * a / (f * limits.j_max)
        slack = (a * t_r) ** 2 / (2.0 * a_b)
        # Per joint (1 / (2 a_b), dt + t_r + a t_r / a_b, lower, upper) as Python floats: the
        # check loops over them.
        self._joints = list(zip((0.5 / a_b).tolist(), (dt + t_r + a * t_r / a_b).tolist(),
                                (limits.q_min + slack).tolist(),
                                (limits.q_max - slack).tolist(), strict=True))
        self._slack = slack.tolist()

    def stop_position(self, j: int, q: float, dq: float) -> float:
        """Where joint ``j`` estimated at ``q`` (rad) moving at ``dq`` (rad/s) is bounded to
        stop toward the side it moves to, from the worst true state (rad):
        ``q + sign(dq) (k sigma_q + d(|dq| + k sigma_v))``."""
        inv_two_a, lead, _, _ = self._joints[j]
        if self._widened:
            v = abs(dq) + self._mv
            return q + math.copysign(self._mq + v * v * inv_two_a + v * lead + self._slack[j],
                                     dq)
        return q + dq * abs(dq) * inv_two_a + dq * lead + math.copysign(self._slack[j], dq)

    def check(self, tcp_pos: Sequence[float], shaped_pos: Sequence[float],
              q: Sequence[float], dq: Sequence[float]) -> tuple[str, str, dict] | None:
        """``(kind, message, detail)`` of a fault, or None.

        Parameters
        ----------
        tcp_pos, shaped_pos : sequence of float, shape (3,)
            TCP (from the known joint state) and shaped reference positions (m).
        q, dq : sequence of float, shape (7,)
            Known joint positions (rad) and velocities (rad/s).
        """
        (x, y, z), (xr, yr, zr) = tcp_pos, shaped_pos
        ex, ey, ez = x - xr, y - yr, z - zr
        error_sq = ex * ex + ey * ey + ez * ez
        if error_sq > self.max_error_sq:
            error = math.sqrt(error_sq)
            return ("unreachable", f"tracking error {1e3 * error:.1f} mm exceeds "
                    f"{1e3 * self.max_error:.1f} mm: the target is out of reach",
                    {"tracking_error_m": error})
        # One loop per case, no index: the 1 kHz loop passes through here without a fault;
        # the joint that tripped is looked up again only then.
        if self._widened:
            mq, mv = self._mq, self._mv
            for qj, vj, (inv_two_a, lead, lower, upper) in zip(q, dq, self._joints,
                                                              strict=True):
                hi, lo = vj + mv, vj - mv
                if (qj + mq + hi * abs(hi) * inv_two_a + hi * lead > upper
                        or qj - mq + lo * abs(lo) * inv_two_a + lo * lead < lower):
                    return self._joint_fault(q, dq)
        else:
            for qj, vj, (inv_two_a, lead, lower, upper) in zip(q, dq, self._joints,
                                                              strict=True):
                stop = qj + vj * abs(vj) * inv_two_a + vj * lead
                if stop > upper or stop < lower:
                    return self._joint_fault(q, dq)
        return None

    def _joint_fault(self, q: Sequence[float], dq: Sequence[float]) -> tuple[str, str, dict]:
        """The fault of the first joint that trips :meth:`check` (one does)."""
        mq, mv = self._mq, self._mv
        for j, (qj, vj, (inv_two_a, lead, lower, upper)) in enumerate(
                zip(q, dq, self._joints, strict=True)):
            if self._widened:
                hi, lo = vj + mv, vj - mv
                tripped = (qj + mq + hi * abs(hi) * inv_two_a + hi * lead > upper
                           or qj - mq + lo * abs(lo) * inv_two_a + lo * lead < lower)
            else:
                stop = qj + vj * abs(vj) * inv_two_a + vj * lead
                tripped = stop > upper or stop < lower
            if tripped:
                lim = self.limits
                return ("joint_limit", f"joint {j + 1} at {qj:.4f} rad moving {vj:.3f} rad/s "
                        f"could not stop within its limits [{lim.q_min[j]:.4f}, "
                        f"{lim.q_max[j]:.4f}] rad", {"joint": j + 1, "q_rad": qj,
                                                     "dq_rad_s": vj})
        raise AssertionError("no joint trips the check")  # unreachable: check found one


class CollisionGuard:
    """The fault ``collision``: the arm touching a collidable scene body, or about to.

    A contact point between an arm link and a scene body after a step is a collision. So is a
    gap (PyBullet's closest points) smaller than what the brake needs to stop short of it: with
    ``v`` the closing speed of the closest pair (from the change of the gap over a period) and
    ``T`` the brake's stop time from the known joint velocities (``max_j |dq_j| / (f a_j)`` plus
    the jerk ramps ``2 t_r``), the gap covered while braking is bounded by
    ``v (T / 2 + t_r + dt)`` (the speed falls about linearly), and the guard keeps
    ``margin_m`` on top: it stops the arm before the contact, where the impact's accelerations
    would be beyond any limit. Checked only when the scene has collidable bodies.

    Parameters
    ----------
    limits : PandaLimits
    dt : float
        Control period (s).
    brake_fraction : float
        The fraction ``f`` of the acceleration limits the brake plans with.
    margin_m : float
        Gap kept on top of the braking distance (m).
    horizon_m : float
        Gaps beyond this are not looked at (m).
    """

    def __init__(self, limits: PandaLimits, dt: float, brake_fraction: float,
                 margin_m: float = 0.005, horizon_m: float = 0.2) -> None:
        self.dt, self.margin, self.horizon = dt, margin_m, horizon_m
        t_r = 2.0 * limits.a_max / limits.j_max
        self._t_ramp = float(t_r.max())
        self._inv_a = (1.0 / (brake_fraction * limits.a_max)).tolist()
        self._previous: tuple[str, str, float] | None = None

    def check(self, plant, dq: Sequence[float]) -> tuple[str, str, dict] | None:
        """``(kind, message, detail)`` of a collision fault after a step, or None.

        Parameters
        ----------
        plant : executor.plant.Plant
        dq : sequence of float, shape (7,)
            Known joint velocities (rad/s).
        """
        contacts = plant.contacts()
        if contacts:
            c = max(contacts, key=lambda c: c.normal_force_n)
            return ("collision", f"{c.link} touched {c.body!r} ({len(contacts)} contact "
                    f"points, normal force up to {c.normal_force_n:.3g} N)",
                    {"link": c.link, "body": c.body, "normal_force_n": c.normal_force_n,
                     "n_contacts": len(contacts), "contact": True})
        gap = plant.clearance(self.horizon)
        previous, self._previous = self._previous, None
        if gap is None:
            return None
        self._previous = (gap.link, gap.body, gap.distance_m)
        closing = 0.0
        if previous is not None and previous[:2] == (gap.link, gap.body):
            closing = max(0.0, (previous[2] - gap.distance_m) / self.dt)
        stop_time = max(abs(v) * k for v, k in zip(dq, self._inv_a, strict=True))
        stop_time += 2.0 * self._t_ramp
        needed = self.margin + closing * (0.5 * stop_time + self._t_ramp + self.dt)
        if gap.distance_m > needed:
            return None
        return ("collision", f"{gap.link} about to touch {gap.body!r}: {1e3 * gap.distance_m:.1f}"
                f" mm away closing at {closing:.3g} m/s, {1e3 * needed:.1f} mm needed to stop",
                {"link": gap.link, "body": gap.body, "distance_m": gap.distance_m,
                 "closing_m_s": closing, "contact": False})


def as_fault(exc: Exception, i: int) -> Fault:
    """The :class:`Fault` an error raised at tick ``i`` stands for (a Fault is returned as is)."""
    if isinstance(exc, Fault):
        return exc
    if isinstance(exc, QPInfeasibleError):
        kind = "qp_infeasible"
    elif isinstance(exc, QPError):
        kind = "qp_error"
    elif isinstance(exc, ShapingError):
        kind = "shaping_error"
    elif isinstance(exc, InvalidConfigurationError):
        kind = "nan"
    else:
        kind = "unreachable"
    return Fault(kind, f"{type(exc).__name__}: {exc}", i)


__all__ = ["FAULTS", "CollisionGuard", "Fault", "Watchdog", "as_fault"]
