"""Objective terms of the differential-IK QP over the joint velocity command ``v`` (rad/s).

:class:`Task` is the contract; :class:`FrameTask`, :class:`PostureTask` and :class:`DampingTask`
implement it. Targets are velocities: a feedforward reference plus a proportional correction of
the current error (closed-loop inverse kinematics), all in the base frame.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
import scipy.linalg.lapack

from controllers.errors import InvalidConfigurationError
from controllers.kinematics import Kinematics

_dpotrf = scipy.linalg.lapack.dpotrf
_log3 = pin.log3


class Task(abc.ABC):
    """One term of the QP objective ``min_v 1/2 v^T H v + c^T v``.

    A task asks for ``A v = b`` in a weighted least-squares sense, i.e. it adds the cost
    ``1/2 ||A v - b||^2_W`` with ``A`` of shape ``(m, n)`` (rows in the task's own units per
    rad/s of joint velocity), ``b`` the desired task velocity (m/s, rad/s or rad/s) and ``W``
    symmetric positive semi-definite. Expanded, and dropping the constant:

    ``H += A^T W A``  and  ``c -= A^T W b``

    (the sign of ``c``: the linear term of ``1/2 ||A v - b||^2`` is ``-b^T A v``). Weights are
    relative to the frame task's translation rows (per (m/s)^2), so a weight of 1e-3 on a
    joint-space term makes 1 rad/s cost as much as 3.2 cm/s of TCP velocity error. Every task
    is convex, so any sum of tasks is, and ``H`` stays symmetric.

    Implementations write into the caller's arrays in place (the 1 kHz loop allocates
    nothing): ``H`` and ``c`` are the :class:`~controllers.qp.QPWorkspace` buffers.
    """

    @abc.abstractmethod
    def contribute(self, kin: Kinematics, H: np.ndarray, c: np.ndarray) -> None:
        """Add this task's ``A^T W A`` to ``H`` (n, n) and ``-A^T W b`` to ``c`` (n,), in place.

        Parameters
        ----------
        kin : Kinematics
            TCP pose and Jacobian at the configuration ``kin.q`` (rad).
        H : numpy.ndarray, shape (n, n)
            Hessian accumulated so far (C-contiguous).
        c : numpy.ndarray, shape (n,)
            Linear term accumulated so far.
        """


def _nonnegative(value: float, name: str, allow_inf: bool = False) -> float:
    value = float(value)
    if not (value >= 0 and (allow_inf or math.isfinite(value))):
        raise InvalidConfigurationError(f"{name} must be finite and >= 0, got {value}")
    return value


def _diagonal(H: np.ndarray) -> np.ndarray:
    """Writable view of the diagonal of a C-contiguous square matrix."""
    if not H.flags.c_contiguous:
        raise ValueError("H must be C-contiguous (a QPWorkspace array)")
    return H.reshape(-1)[:: H.shape[0] + 1]


class FrameTask(Task):
    """Track a TCP position and orientation.

    Desired twist ``xi = [v_ref + k_p e_p; w_ref + k_o e_o]`` with ``e_p = p_ref - p`` and the
    world-frame rotation error ``e_o = log3(R_ref R^T)``; cost
    ``1/2 (w_p ||J_v v - xi_v||^2 + w_o ||J_w v - xi_w||^2)``, i.e. :class:`Task` with
    ``A = J`` (6, n; LOCAL_WORLD_ALIGNED, rows m/s and rad/s per rad/s), ``b = xi`` and
    ``W = diag(w_p I_3, w_o I_3)``. Errors are target minus current, so a positive gain drives
    the TCP toward the target. For large errors the gain drops
    to ``sqrt(2 d / |e|)`` (feedback speed ``sqrt(2 d |e|)``, the largest that deceleration
    ``d`` stops within the error), so that joint acceleration limits do not turn a large
    error into a limit cycle.

    Parameters
    ----------
    position_weight, orientation_weight : float
        Weights of the translation and rotation rows (per (m/s)^2 and per (rad/s)^2).
    position_gain, orientation_gain : float
        Proportional feedback gains (1/s).
    position_deceleration, orientation_deceleration : float
        ``d`` of the square-root law (m/s^2, rad/s^2); inf keeps the loop proportional.

    Attributes
    ----------
    error : numpy.ndarray, shape (6,)
        ``[e_p (m); e_o (rad)]`` at the last :meth:`twist` (called by :meth:`contribute` and
        :meth:`normal_equations`).
    position_error, orientation_error : float
        ``|e_p|`` (m) and ``|e_o|`` (rad) at the last :meth:`twist`.
    """

    def __init__(self, *, position_weight: float = 1.0, orientation_weight: float = 1.0,
                 position_gain: float = 100.0, orientation_gain: float = 100.0,
                 position_deceleration: float = np.inf,
                 orientation_deceleration: float = np.inf) -> None:
        self.position_weight = _nonnegative(position_weight, "position_weight")
        self.orientation_weight = _nonnegative(orientation_weight, "orientation_weight")
        self.position_gain = _nonnegative(position_gain, "position_gain")
        self.orientation_gain = _nonnegative(orientation_gain, "orientation_gain")
        self._w = np.repeat([self.position_weight, self.orientation_weight], 3)[:, None]
        self.position_deceleration = _nonnegative(position_deceleration,
                                                  "position_deceleration", allow_inf=True)
        self.orientation_deceleration = _nonnegative(orientation_deceleration,
                                                     "orientation_deceleration", allow_inf=True)
        self._kp_cap = math.sqrt(2.0 * self.position_deceleration)
        self._ko_cap = math.sqrt(2.0 * self.orientation_deceleration)
        self.position_error = 0.0
        self.orientation_error = 0.0
        self._unit_weights = self.position_weight == self.orientation_weight == 1.0
        self._xi = np.zeros(6)
        self.target_position = np.zeros(3)
        self.target_rotation = np.eye(3)
        self.target_velocity: np.ndarray | None = None
        self.target_angular_velocity: np.ndarray | None = None
        self._error = (0.0,) * 6
        self._R_err = np.zeros((3, 3))
        self._n = -1

    @property
    def error(self) -> np.ndarray:
        """``[e_p (m); e_o (rad)]``, shape (6,), at the last :meth:`twist` (a new array)."""
        return np.array(self._error)

    def set_target(self, position: np.ndarray, rotation: np.ndarray,
                   velocity: np.ndarray | None = None,
                   angular_velocity: np.ndarray | None = None) -> None:
        """Set the reference pose (m, (3, 3)) and twist (m/s, rad/s; None for zero).

        The arrays are referenced, not copied (this runs every control period): they are read
        at the next :meth:`contribute`.
        """
        self.target_position = position
        self.target_rotation = rotation
        self.target_velocity = velocity
        self.target_angular_velocity = angular_velocity

    def _allocate(self, n: int) -> None:
        self._n = n
        self._WJ = np.zeros((6, n))
        self._H = np.zeros((n, n))
        self._g = np.zeros(n)

    def twist(self, kin: Kinematics) -> np.ndarray:
        """Desired TCP twist ``xi`` (m/s, rad/s), shape (6,), at the kinematics ``kin``.

        Updates :attr:`error`, :attr:`position_error` and :attr:`orientation_error`. The
        returned array is a buffer of this task, overwritten by the next call.
        """
        v, w = self.target_velocity, self.target_angular_velocity
        return self.twist_to(kin, self.target_position.tolist(), self.target_rotation,
                             None if v is None else v.tolist(),
                             None if w is None else w.tolist())

    def twist_to(self, kin: Kinematics, position: Sequence[float], rotation: np.ndarray,
                 velocity: Sequence[float] | None = None,
                 angular_velocity: Sequence[float] | None = None) -> np.ndarray:
        """:meth:`twist` toward a target given as floats, not set by :meth:`set_target`.

        ``position`` (m), ``velocity`` (m/s) and ``angular_velocity`` (rad/s) are three floats
        each (None: zero), ``rotation`` a (3, 3) array; the same arithmetic as :meth:`twist`,
        for a caller that holds the target as lists (the 1 kHz loop).
        """
        # On Python floats: for three- and six-vectors that is cheaper than numpy calls, and
        # it rounds the same way (one product and one sum per entry).
        r0, r1, r2 = position
        p0, p1, p2 = kin.position.tolist()
        e0, e1, e2 = r0 - p0, r1 - p1, r2 - p2
        # ndarray.dot rather than np.dot: it skips the __array_function__ dispatch, ~0.5 µs of
        # each small product here.
        e3, e4, e5 = _log3(rotation.dot(kin.rotation.T, out=self._R_err)).tolist()
        self.position_error = pe = math.hypot(e0, e1, e2)
        self.orientation_error = oe = math.hypot(e3, e4, e5)
        # Square-root law far from the target: the feedback speed sqrt(2 d e) is one that can
        # still be stopped within the error at deceleration d, so a large error is closed
        # without the overshoot of a saturated proportional loop.
        kp = min(self.position_gain, self._kp_cap / math.sqrt(pe or 1.0))
        ko = min(self.orientation_gain, self._ko_cap / math.sqrt(oe or 1.0))
        x0, x1, x2, x3, x4, x5 = kp * e0, kp * e1, kp * e2, ko * e3, ko * e4, ko * e5
        if velocity is not None:
            v0, v1, v2 = velocity
            x0, x1, x2 = x0 + v0, x1 + v1, x2 + v2
        if angular_velocity is not None:
            w0, w1, w2 = angular_velocity
            x3, x4, x5 = x3 + w0, x4 + w1, x5 + w2
        self._error = (e0, e1, e2, e3, e4, e5)
        xi = self._xi
        xi[:] = (x0, x1, x2, x3, x4, x5)
        return xi

    def normal_equations(self, kin: Kinematics, H: np.ndarray, g: np.ndarray,
                         xi: np.ndarray | None = None) -> None:
        """Write ``H = J^T W J`` (n, n) and ``g = J^T W xi`` (n,) in place (overwrite).

        The task's cost is ``1/2 v^T H v - g^T v`` plus a constant; :meth:`contribute` adds
        it to a QP, the controller writes it directly as the first term of its objective.
        ``xi`` (shape (6,)) is the twist if already computed (:meth:`twist_to`), else
        :meth:`twist` at ``kin``.
        """
        J = kin.jacobian
        if J.shape[1] != self._n:
            self._allocate(J.shape[1])
        if xi is None:
            xi = self.twist(kin)
        if self._unit_weights:  # W = I: skip a (6, n) product every control period
            WJ = J
        else:
            WJ = np.multiply(self._w, J, out=self._WJ)
        J.T.dot(WJ, out=H)
        xi.dot(WJ, out=g)

    def contribute(self, kin: Kinematics, H: np.ndarray, c: np.ndarray) -> None:
        """Add this task to ``H`` (n, n) and ``c`` (n,) in place."""
        n = kin.jacobian.shape[1]
        if n != self._n:
            self._allocate(n)
        self.normal_equations(kin, self._H, self._g)
        H += self._H
        c -= self._g


class PostureTask(Task):
    """Pull the joints toward a reference posture (regularizes the redundant direction).

    Cost ``1/2 w ||v - k (q_ref - q)||^2``: :class:`Task` with ``A = I``, ``b = k (q_ref - q)``
    (rad/s; target minus current) and ``W = w I``.

    Parameters
    ----------
    target : numpy.ndarray, shape (n,)
        Reference posture (rad).
    weight : float
        Weight per (rad/s)^2; keep it small against the frame task.
    gain : float
        Proportional gain (1/s).
    """

    def __init__(self, *, target: np.ndarray, weight: float = 1e-3, gain: float = 1.0) -> None:
        self.weight = _nonnegative(weight, "posture weight")
        self.gain = _nonnegative(gain, "posture gain")
        self.target = np.array(target, dtype=float)
        self._buf = np.empty_like(self.target)
        self._diag_of: np.ndarray | None = None

    def gradient(self, q: np.ndarray) -> np.ndarray:
        """Linear term ``w k (q - q_ref)`` of the cost at ``q`` (rad), shape (n,).

        The quadratic term is ``w I``. The returned array is a buffer of this task,
        overwritten by the next call.
        """
        buf = np.subtract(q, self.target, out=self._buf)
        buf *= self.gain * self.weight
        return buf

    def contribute(self, kin: Kinematics, H: np.ndarray, c: np.ndarray) -> None:
        """Add this task to ``H`` (n, n) and ``c`` (n,) in place."""
        c += self.gradient(kin.q)
        if H is not self._diag_of:
            self._diag_of, self._diag = H, _diagonal(H)
        self._diag += self.weight


class DampingTask(Task):
    """Levenberg–Marquardt damping ``1/2 lambda ||v||^2`` that grows near singularities.

    ``lambda = damping + singular_damping (1 - w / w0)^2`` when the manipulability
    ``w = sqrt(det(J J^T))`` (Yoshikawa) drops below ``w0``, else ``damping`` (the damped
    least-squares rule of Nakamura and Hanafusa). Near a singularity the damping trades
    tracking accuracy for bounded joint velocities. :class:`Task` with ``A = I``, ``b = 0`` and
    ``W = lambda I`` (per (rad/s)^2).

    Parameters
    ----------
    damping : float
        Base damping per (rad/s)^2, >= 0.
    singular_damping : float
        Extra damping at ``w = 0``, >= 0.
    manipulability_threshold : float
        ``w0``, manipulability below which the extra damping starts, >= 0.

    Attributes
    ----------
    value : float
        ``lambda`` at the last :meth:`contribute`.
    manipulability : float
        ``w`` at the last :meth:`contribute`.
    """

    def __init__(self, *, damping: float = 1e-6, singular_damping: float = 1e-2,
                 manipulability_threshold: float = 0.01) -> None:
        self.damping = _nonnegative(damping, "damping")
        self.singular_damping = _nonnegative(singular_damping, "singular_damping")
        self.manipulability_threshold = _nonnegative(manipulability_threshold,
                                                     "manipulability_threshold")
        self.value = self.damping
        self.manipulability = np.inf
        self._JJt = np.zeros((0, 0))
        self._diag_of: np.ndarray | None = None

    def lambda_at(self, jacobian: np.ndarray) -> float:
        """Damping ``lambda`` for a Jacobian of shape (m, n), m <= n (sets
        :attr:`manipulability`, leaves :attr:`value`)."""
        value, lam = self.value, self.update(jacobian)
        self.value = value
        return lam

    def update(self, jacobian: np.ndarray) -> float:
        """Set :attr:`value` (and :attr:`manipulability`) for ``jacobian`` and return it."""
        m = jacobian.shape[0]
        JJt = self._JJt
        if JJt.shape[0] != m:
            # Fortran order, written through its C-ordered transpose (J J^T is symmetric:
            # NumPy's syrk mirrors one triangle), so LAPACK factors it in place, no copy.
            JJt = self._JJt = np.empty((m, m), order="F")
            self._JJt_c = JJt.T
        jacobian.dot(jacobian.T, out=self._JJt_c)
        # det(J J^T) = prod(diag(U))^2 for the Cholesky factor U; a failed factorization
        # (info > 0) means J J^T is singular to machine precision, i.e. w = 0. (Positional
        # arguments, lower = 0, clean = 0 (only the diagonal is read), overwrite_a = 1: keyword
        # parsing costs f2py more than the 6 x 6 factorization.)
        U, info = _dpotrf(JJt, 0, 0, 1)
        w = math.prod(U.diagonal().tolist()) if info == 0 else 0.0
        self.manipulability = w
        w0 = self.manipulability_threshold
        lam = self.damping
        if w < w0:
            lam += self.singular_damping * (1.0 - w / w0) ** 2
        self.value = lam
        return lam

    def contribute(self, kin: Kinematics, H: np.ndarray, c: np.ndarray) -> None:
        """Add ``lambda I`` to ``H`` (n, n) in place."""
        self.update(kin.jacobian)
        if H is not self._diag_of:
            self._diag_of, self._diag = H, _diagonal(H)
        self._diag += self.value
