"""Constraints of the differential-IK QP over the joint velocity command ``v`` (rad/s).

Two contracts: :class:`BoundLimit` (joint limits as box bounds ``lb <= v <= ub``, the cheapest
constraints for every solver) and :class:`RowLimit` (inequality rows ``G v <= h``). The command
``v`` is held for one control period ``dt``: ``q_next = q + v dt``. Implementations:
:class:`ConfigurationLimit`, :class:`VelocityLimit`, :class:`AccelerationLimit` (bounds) and
:class:`CartesianVelocityLimit` (rows).
"""

from __future__ import annotations

import abc
import operator
from collections.abc import Sequence

import numpy as np

from controllers.errors import InvalidConfigurationError
from controllers.kinematics import Kinematics


class BoundLimit(abc.ABC):
    """A joint limit expressed as box bounds on the velocity command ``v`` (rad/s).

    Bounds of several limits are *intersected* in place: :meth:`bounds` may only lower ``ub``
    and raise ``lb`` (``ub = min(ub, own upper)``, ``lb = max(lb, own lower)``), so the caller
    starts them at ``+inf``/``-inf``. A limit whose bounds cross for some joint (``lb > ub``)
    means no command satisfies it; :func:`controllers.qp.build_qp` merges crossings of rounding
    size and reports the others (:class:`~controllers.errors.QPInfeasibleError`), naming the
    limit by :attr:`name`.

    Attributes
    ----------
    name : str
        Short name used in error messages ("position", "velocity", ...).
    """

    name: str = "limit"

    @abc.abstractmethod
    def bounds(self, q: np.ndarray, dq_prev: np.ndarray, dt: float, lb: np.ndarray,
               ub: np.ndarray) -> None:
        """Intersect ``[lb, ub]`` with this limit's bounds at the current state, in place.

        Parameters
        ----------
        q : numpy.ndarray, shape (n,)
            Measured configuration (rad).
        dq_prev : numpy.ndarray, shape (n,)
            Previous velocity command (rad/s).
        dt : float
            Control period (s), the time ``v`` is held.
        lb, ub : numpy.ndarray, shape (n,)
            Lower and upper bounds on ``v`` (rad/s), updated in place.
        """


class RowLimit(abc.ABC):
    """A limit expressed as ``n_rows`` linear inequality rows ``G v <= h`` on the command.

    ``G`` has units of the constrained quantity per rad/s (e.g. m/s per rad/s for a TCP
    velocity) and ``h`` the quantity's units; rows are written in place into the slices of
    the :class:`~controllers.qp.QPWorkspace` that :func:`controllers.qp.build_qp` hands over.

    Attributes
    ----------
    name : str
        Short name used in error messages.
    n_rows : int
        Number of rows written by :meth:`inequalities`.
    """

    name: str = "rows"
    n_rows: int = 0

    @abc.abstractmethod
    def inequalities(self, kin: Kinematics, G: np.ndarray, h: np.ndarray) -> None:
        """Write the rows ``G v <= h`` at the kinematics ``kin``, in place.

        Parameters
        ----------
        kin : Kinematics
            TCP pose and Jacobian at the measured configuration.
        G : numpy.ndarray, shape (n_rows, n)
        h : numpy.ndarray, shape (n_rows,)
        """


def _positive_vector(x: np.ndarray, name: str) -> np.ndarray:
    arr = np.array(x, dtype=float)
    if arr.ndim != 1 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InvalidConfigurationError(f"{name} must be a 1-D array of finite values > 0, got "
                                        f"{x!r}")
    return arr


def braking_velocity(distance: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Largest velocity command from which a joint can still stop within ``distance``.

    The command is held for ``dt`` and may change by at most ``a_max dt`` per period, so braking
    as hard as allowed from ``v = (m + r) a dt`` (``m`` integer, ``0 <= r < 1``) travels
    ``T(v) = dt sum_k max(v - k a dt, 0) = a dt^2 [m (m + 1) / 2 + (m + 1) r]``. This returns
    ``T^{-1}(distance)``, the discrete-time form of ``v <= sqrt(2 a (q_max - q))``. Because
    ``T(v) = v dt + T(v - a dt)``, a command at this bound leaves the next period's bound
    reachable within the acceleration limit, and ``T(v) >= v dt`` makes it imply the one-step
    position bound ``v <= distance / dt``.

    Parameters
    ----------
    distance : numpy.ndarray, shape (n,)
        Distance to the position limit (rad); negative values are treated as 0.
    a_max : numpy.ndarray, shape (n,)
        Deceleration available (rad/s^2), > 0.
    dt : float
        Control period (s).

    Returns
    -------
    numpy.ndarray, shape (n,)
        Velocity bound (rad/s), >= 0.
    """
    step = a_max * dt
    units = np.maximum(distance, 0.0) / (step * dt)
    m = np.floor(0.5 * (np.sqrt(1.0 + 8.0 * units) - 1.0))
    r = np.clip((units - 0.5 * m * (m + 1.0)) / (m + 1.0), 0.0, 1.0)
    return (m + r) * step


class ConfigurationLimit(BoundLimit):
    """Joint position limits as velocity bounds that keep braking possible.

    ``v <= min(B(q_max - q), (q_max - q) / dt, v_cap)`` and symmetrically below, with ``B`` the
    :func:`braking_velocity`: a joint approaching its limit is slowed early enough to stop at
    the limit under its acceleration limit. Beyond a limit (measured ``q`` outside the range) the
    bound asks for a step back inside.

    Parameters
    ----------
    q_min, q_max : numpy.ndarray, shape (n,)
        Position limits (rad).
    a_max : numpy.ndarray, shape (n,)
        Deceleration assumed when braking (rad/s^2): at most the QP's acceleration limit
        (equal, the bounds stay consistent under exact tracking; smaller leaves slack for
        measured positions ahead of the commanded ones).
    v_cap : numpy.ndarray, shape (n,), optional
        Velocity (rad/s) at which the bounds are capped, normally the velocity limit imposed
        anyway. Far from the limits (where ``B >= v_cap``) the braking bound then needs no
        evaluation, which is the common case in a 1 kHz loop.
    """

    name = "position"

    def __init__(self, *, q_min: np.ndarray, q_max: np.ndarray, a_max: np.ndarray,
                 v_cap: np.ndarray | None = None) -> None:
        self.q_min = np.array(q_min, dtype=float)
        self.q_max = np.array(q_max, dtype=float)
        self.a_max = _positive_vector(a_max, "a_max")
        if not (self.q_min.shape == self.q_max.shape == self.a_max.shape
                and np.all(self.q_min < self.q_max)):
            raise InvalidConfigurationError("q_min < q_max and a_max must be (n,) arrays")
        n = self.q_min.size
        self.v_cap = (np.full(n, np.inf) if v_cap is None
                      else _positive_vector(v_cap, "v_cap"))
        if self.v_cap.shape != (n,):
            raise InvalidConfigurationError(f"v_cap must have shape ({n},)")
        self._v_cap2 = np.concatenate([self.v_cap, self.v_cap])
        self._dist = np.empty(2 * n)
        self._a2 = np.concatenate([self.a_max, self.a_max])
        self._dt = None

    def _prepare(self, dt: float) -> None:
        # Distance from a limit beyond which every bound exceeds v_cap: T(v_cap), plus a margin
        # for rounding. Inside [q_min + d, q_max - d] this limit is inactive.
        step = self.a_max * dt
        finite = np.isfinite(self.v_cap)
        units = np.where(finite, self.v_cap, 0.0) / step
        m = np.floor(units)
        travel = step * dt * (0.5 * m * (m + 1.0) + (m + 1.0) * (units - m))
        travel = np.where(finite, travel * (1.0 + 1e-9) + 1e-12, np.inf)
        self._q_hi = (self.q_max - travel).tolist()
        self._q_lo = (self.q_min + travel).tolist()
        self._dt = dt

    def active(self, q: np.ndarray, dt: float) -> bool:
        """Whether some joint is close enough to a limit for its bound to be below ``v_cap``."""
        return self.active_at(q.tolist(), dt)

    def active_at(self, qs: Sequence[float], dt: float) -> bool:
        """:meth:`active` for ``q`` given as a list of floats (rad)."""
        if dt != self._dt:
            self._prepare(dt)
        # Comparing seven Python floats beats four numpy calls here (1 kHz loop).
        if len(qs) != len(self._q_hi):
            raise ValueError(f"q has {len(qs)} joints, the limits {len(self._q_hi)}")
        return any(map(operator.gt, qs, self._q_hi)) or any(map(operator.lt, qs, self._q_lo))

    def bounds(self, q: np.ndarray, dq_prev: np.ndarray, dt: float, lb: np.ndarray,
               ub: np.ndarray) -> None:
        """Intersect ``[lb, ub]`` (rad/s, shape (n,)) with this limit's bounds, in place.

        Where the bound would exceed ``v_cap`` nothing is written: intersected with a velocity
        limit at ``v_cap`` or below, the result is exact.
        """
        if not self.active(q, dt):
            return
        n = q.size
        dist = self._dist
        np.subtract(self.q_max, q, out=dist[:n])
        np.subtract(q, self.q_min, out=dist[n:])
        # min with d/dt only matters beyond a limit (there B = 0 and d < 0).
        v = np.minimum(braking_velocity(dist, self._a2, dt), dist / dt)
        np.minimum(v, self._v_cap2, out=v)
        np.minimum(ub, v[:n], out=ub)
        np.maximum(lb, -v[n:], out=lb)


class VelocityLimit(BoundLimit):
    """Joint velocity limits ``|v| <= v_max`` (rad/s).

    Parameters
    ----------
    v_max : numpy.ndarray, shape (n,)
        Velocity limit (rad/s), > 0.

    Attributes
    ----------
    v_min : numpy.ndarray, shape (n,)
        ``-v_max`` (rad/s), the lower bound.
    """

    name = "velocity"

    def __init__(self, *, v_max: np.ndarray) -> None:
        self.v_max = _positive_vector(v_max, "v_max")
        self.v_min = -self.v_max

    def bounds(self, q: np.ndarray, dq_prev: np.ndarray, dt: float, lb: np.ndarray,
               ub: np.ndarray) -> None:
        """Intersect ``[lb, ub]`` (rad/s, shape (n,)) with ``[-v_max, v_max]``, in place."""
        np.minimum(ub, self.v_max, out=ub)
        np.maximum(lb, self.v_min, out=lb)


class AccelerationLimit(BoundLimit):
    """Joint acceleration limits w.r.t. the previous command: ``|v - v_prev| <= a_max dt``.

    Parameters
    ----------
    a_max : numpy.ndarray, shape (n,)
        Acceleration limit (rad/s^2), > 0.
    """

    name = "acceleration"

    def __init__(self, *, a_max: np.ndarray) -> None:
        self.a_max = _positive_vector(a_max, "a_max")
        self._buf = np.empty_like(self.a_max)
        self._step = np.empty_like(self.a_max)
        self._dt = None

    def max_change(self, dt: float) -> np.ndarray:
        """``a_max dt`` (rad/s), shape (n,): the largest change of command in one period."""
        if dt != self._dt:
            np.multiply(self.a_max, dt, out=self._step)
            self._dt = dt
        return self._step

    def bounds(self, q: np.ndarray, dq_prev: np.ndarray, dt: float, lb: np.ndarray,
               ub: np.ndarray) -> None:
        """Intersect ``[lb, ub]`` (rad/s, shape (n,)) with ``v_prev -+ a_max dt``, in place."""
        self.max_change(dt)
        buf = self._buf
        np.add(dq_prev, self._step, out=buf)
        np.minimum(ub, buf, out=ub)
        np.subtract(dq_prev, self._step, out=buf)
        np.maximum(lb, buf, out=lb)


class CartesianVelocityLimit(RowLimit):
    """TCP translation speed limit as six inequality rows ``|J_v v|_i <= v_max / sqrt(3)``.

    The box inscribed in the speed ball ``||J_v v|| <= v_max`` keeps the constraint linear.

    Parameters
    ----------
    v_max : float
        TCP speed limit (m/s), > 0.
    """

    name = "cartesian velocity"
    n_rows = 6

    def __init__(self, *, v_max: float) -> None:
        if not (np.isfinite(v_max) and v_max > 0):
            raise InvalidConfigurationError(f"v_max must be > 0 m/s, got {v_max}")
        self.v_max = float(v_max)

    def inequalities(self, kin: Kinematics, G: np.ndarray, h: np.ndarray) -> None:
        """Write the rows ``G v <= h``, ``G`` shape (6, n), ``h`` shape (6,), in place."""
        Jv = kin.jacobian[:3]
        G[:3] = Jv
        np.negative(Jv, out=G[3:])
        h[:] = self.v_max / np.sqrt(3.0)
