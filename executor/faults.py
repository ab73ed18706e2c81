"""What stops the arm: the fault kinds, the per-tick watchdog and the mapping of errors to faults.

A fault is a result, not an exception: the loop raises :class:`Fault` only internally, brakes
the arm and reports the fault's kind (one of :data:`FAULTS`) as the run's status.
"""

from __future__ import annotations

import math

from controllers.errors import InvalidConfigurationError, QPError, QPInfeasibleError
from executor.errors import ExecutorError, ShapingError

FAULTS = ("unreachable", "qp_infeasible", "qp_error", "joint_limit", "nan", "shaping_error",
          "simulation_error")
# Slack on "cannot stop before the joint limit" (rad): below encoder resolution, above rounding.
_JOINT_LIMIT_TOL = 1e-3


class Fault(ExecutorError):
    """What made the loop stop the arm; returned in results, raised only inside the loop.

    Attributes
    ----------
    kind : str
        One of :data:`FAULTS`.
    message : str
        What happened and the numbers behind it.
    tick : int
        Control tick at which it was detected.
    """

    def __init__(self, kind: str, message: str, tick: int) -> None:
        super().__init__(message)
        self.kind, self.message, self.tick = kind, message, tick


class Watchdog:
    """Faults visible in the state a step reached (limits precomputed: it runs every tick)."""

    def __init__(self, lim, max_tracking_error_m: float) -> None:
        self.lim = lim
        self.max_error = max_tracking_error_m
        self.max_error_sq = max_tracking_error_m**2
        # Per joint (1 / (2 a_max), lower, upper) as Python floats: the check loops over them.
        self._joints = list(zip((0.5 / lim.a_max).tolist(),
                                (lim.q_min - _JOINT_LIMIT_TOL).tolist(),
                                (lim.q_max + _JOINT_LIMIT_TOL).tolist(), strict=True))

    def check(self, tcp_pos, shaped_pos, q, dq) -> tuple[str, str] | None:
        """``(kind, message)`` of a fault, or None.

        ``unreachable`` if the TCP is further than the threshold from the shaped reference;
        ``joint_limit`` if a joint cannot stop before its position limit even decelerating at
        its acceleration limit (it would stop at ``q + dq |dq| / (2 a_max)``).

        Parameters
        ----------
        tcp_pos, shaped_pos : sequence of float, shape (3,)
            Executed TCP and shaped reference positions (m); lists or arrays.
        q, dq : sequence of float, shape (7,)
            Joint positions (rad) and velocities (rad/s).
        """
        (x, y, z), (xr, yr, zr) = tcp_pos, shaped_pos
        ex, ey, ez = x - xr, y - yr, z - zr
        error_sq = ex * ex + ey * ey + ez * ez
        if error_sq > self.max_error_sq:
            return ("unreachable", f"tracking error {1e3 * math.sqrt(error_sq):.1f} mm exceeds "
                    f"{1e3 * self.max_error:.1f} mm: the target is out of reach")
        joints = zip(q, dq, self._joints, strict=True)
        for j, (qj, vj, (inv_two_a, lower, upper)) in enumerate(joints):
            stop = qj + vj * abs(vj) * inv_two_a
            if stop > upper or stop < lower:
                lim = self.lim
                return ("joint_limit", f"joint {j + 1} at {qj:.4f} rad moving {vj:.3f} rad/s "
                        f"cannot stop within its limits [{lim.q_min[j]:.4f}, "
                        f"{lim.q_max[j]:.4f}] rad")
        return None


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


__all__ = ["FAULTS", "Fault", "Watchdog", "as_fault"]
