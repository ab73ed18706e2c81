"""The Franka Panda arm as a Pinocchio model: TCP kinematics, Jacobian, IK and dynamics.

The URDF is example-robot-data's ``panda.urdf`` (the same file the simulator loads). It has nine
joints, seven for the arm and two prismatic fingers; the fingers are locked at their neutral
(closed, 0 m) position with :func:`pinocchio.buildReducedModel`, which keeps their mass and
inertia lumped into the hand, so the reduced model is the 7-DoF arm.

The URDF's location, the joint names and Franka's published limits are in
:mod:`controllers.panda_description`.
"""

from __future__ import annotations

import pathlib

import numpy as np
import pinocchio as pin
import scipy.linalg
from scipy.linalg import lapack

from controllers.errors import InvalidConfigurationError, UnreachableTargetError
from controllers.kinematics import Kinematics
from controllers.panda_description import (
    ARM_JOINT_NAMES,
    FINGER_JOINT_NAMES,
    FRANKA_A_MAX,
    FRANKA_J_MAX,
    FRANKA_TAU_MAX,
    FRANKA_V_MAX,
    PandaLimits,
    panda_urdf_path,
)
from controllers.validation import as_finite_vector

# Module-level names for the 1 kHz path (saves attribute lookups on the pinocchio module).
_frame_jacobian = pin.computeFrameJacobian
_LOCAL_WORLD_ALIGNED = pin.LOCAL_WORLD_ALIGNED
_dposv = lapack.dposv


def is_rotation(rows: list) -> bool:
    """Whether the finite 3 x 3 matrix of ``rows`` (lists of floats) is a rotation: the test of
    ``np.allclose(R.T @ R, np.eye(3), atol=1e-6)`` (so 1e-6 + 1e-5 on the diagonal) and
    ``det R > 0``, on nine Python floats (~3 µs instead of ~80 µs; the IK validates its target
    rotation on every call, and the time scaling calls it hundreds of times per run)."""
    (a, b, c), (d, e, f), (g, h, i) = rows
    diagonal = (abs(a * a + d * d + g * g - 1.0), abs(b * b + e * e + h * h - 1.0),
                abs(c * c + f * f + i * i - 1.0))
    off = (abs(a * b + d * e + g * h), abs(a * c + d * f + g * i), abs(b * c + e * f + h * i))
    if max(diagonal) > 1e-6 + 1e-5 or max(off) > 1e-6:
        return False
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0


def solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``a x = b`` for a symmetric positive definite ``a`` (n, n) and ``b`` (n,).

    LAPACK's ``dposv`` (Cholesky), the routine behind ``scipy.linalg.solve(a, b,
    assume_a="pos")``, called without that function's input checks and condition estimate,
    which cost ~70 µs of its ~75 µs at n = 6: the same solution to the bit (tested against
    scipy on random systems). An ``a`` that is not positive definite, or a non-finite
    solution, goes through scipy's solve, which raises as before.
    """
    _, x, info = _dposv(a, b)
    if info != 0 or not np.isfinite(x).all():
        return scipy.linalg.solve(a, b, assume_a="pos")
    return x


class PandaModel:
    """The 7-DoF Panda arm (fingers locked) with its TCP frame and limits.

    Parameters
    ----------
    urdf_path : path-like, optional
        URDF to load; default :func:`panda_urdf_path`.
    tcp_frame : str
        Name of the tool-centre-point frame.

    Attributes
    ----------
    model, data : pinocchio.Model, pinocchio.Data
        The reduced 7-DoF arm and its workspace.
    nq : int
        Number of joints (7).
    joint_names : list of str
        ``["panda_joint1", ..., "panda_joint7"]``.
    limits : PandaLimits
    q_neutral : numpy.ndarray, shape (7,)
        A comfortable ready pose (rad), TCP pointing down in front of the base.
    urdf_path : pathlib.Path
    tcp_frame_id : int
    """

    def __init__(self, urdf_path: str | pathlib.Path | None = None,
                 tcp_frame: str = "panda_hand_tcp") -> None:
        path = panda_urdf_path() if urdf_path is None else pathlib.Path(urdf_path)
        if not path.is_file():
            raise InvalidConfigurationError(f"URDF file {path} does not exist")
        self.urdf_path = path
        full = pin.buildModelFromUrdf(str(path))
        missing = [n for n in ARM_JOINT_NAMES if not full.existJointName(n)]
        if missing:
            raise InvalidConfigurationError(f"URDF {path} has no joints {missing}: not a Panda")
        locked = [full.getJointId(n) for n in FINGER_JOINT_NAMES if full.existJointName(n)]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full))
        self.data = self.model.createData()
        self.nq = self.model.nq
        self.joint_names = [str(n) for n in self.model.names[1:]]
        if self.joint_names != ARM_JOINT_NAMES:
            raise InvalidConfigurationError(
                f"expected joints {ARM_JOINT_NAMES} after locking the fingers, got "
                f"{self.joint_names}"
            )
        if not self.model.existFrame(tcp_frame):
            raise InvalidConfigurationError(f"URDF {path} has no frame {tcp_frame!r}")
        self.tcp_frame = tcp_frame
        self.tcp_frame_id = self.model.getFrameId(tcp_frame)
        # Views into data.oMf[tcp]: Pinocchio updates them in place at every kinematics call.
        self._tcp_translation = self.data.oMf[self.tcp_frame_id].translation
        self._tcp_rotation = self.data.oMf[self.tcp_frame_id].rotation
        self.limits = PandaLimits(
            q_min=self.model.lowerPositionLimit.copy(),
            q_max=self.model.upperPositionLimit.copy(),
            v_max=FRANKA_V_MAX.copy(),
            a_max=FRANKA_A_MAX.copy(),
            j_max=FRANKA_J_MAX.copy(),
            tau_max=FRANKA_TAU_MAX.copy(),
        )
        for arr in (self.limits.q_min, self.limits.q_max, self.limits.v_max, self.limits.a_max,
                    self.limits.j_max, self.limits.tau_max):
            arr.flags.writeable = False
        self.q_neutral = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
        self.q_neutral.flags.writeable = False

    # -- validation ---------------------------------------------------------------------------

    def check_vector(self, x: np.ndarray, name: str = "q", size: int | None = None) -> np.ndarray:
        """Return ``x`` as a float array of shape ``(size,)`` (default ``(nq,)``), all finite.

        Raises
        ------
        InvalidConfigurationError
            On a wrong shape, a non-numeric value, NaN or infinity.
        """
        return as_finite_vector(x, self.nq if size is None else size, name)

    def check_rotation(self, rotation: np.ndarray, name: str = "rotation") -> np.ndarray:
        """Return ``rotation`` as a (3, 3) float array if it is a rotation matrix (tol 1e-6)."""
        try:
            R = np.asarray(rotation, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidConfigurationError(f"{name} must be numeric, got {rotation!r}") from exc
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise InvalidConfigurationError(f"{name} must be a finite (3, 3) array")
        if not is_rotation(R.tolist()):
            raise InvalidConfigurationError(f"{name} is not a rotation matrix (R^T R != I)")
        return R

    # -- kinematics and dynamics --------------------------------------------------------------

    def compute_kinematics(self, q: np.ndarray, out: Kinematics | None = None) -> Kinematics:
        """TCP pose and Jacobian at ``q`` with one Pinocchio pass (no input validation).

        Parameters
        ----------
        q : numpy.ndarray, shape (7,)
            Joint configuration (rad), assumed valid (the control loop validates once).
        out : Kinematics, optional
            Updated without copying (for the 1 kHz loop): afterwards ``out.q`` is ``q`` itself,
            ``out.jacobian`` a fresh array and ``out.position``/``out.rotation`` views into
            :attr:`data`, valid until the next kinematics call on this model.

        Returns
        -------
        Kinematics
            ``out``, or a new Kinematics owning copies if ``out`` is None.
        """
        # computeFrameJacobian runs the forward kinematics of the chain and updates oMf.
        J = _frame_jacobian(self.model, self.data, q, self.tcp_frame_id, _LOCAL_WORLD_ALIGNED)
        if out is None:
            oMf = self.data.oMf[self.tcp_frame_id]
            return Kinematics(np.array(q, dtype=float), oMf.translation.copy(),
                              oMf.rotation.copy(), J)
        out.q = q
        out.jacobian = J
        out.position = self._tcp_translation
        out.rotation = self._tcp_rotation
        return out

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics of the TCP.

        Parameters
        ----------
        q : numpy.ndarray, shape (7,)
            Joint configuration (rad).

        Returns
        -------
        position : numpy.ndarray, shape (3,)
            TCP position in the base frame (m).
        rotation : numpy.ndarray, shape (3, 3)
            TCP orientation in the base frame.
        """
        q = self.check_vector(q)
        pin.forwardKinematics(self.model, self.data, q)
        oMf = pin.updateFramePlacement(self.model, self.data, self.tcp_frame_id)
        return oMf.translation.copy(), oMf.rotation.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """TCP Jacobian, LOCAL_WORLD_ALIGNED.

        Parameters
        ----------
        q : numpy.ndarray, shape (7,)
            Joint configuration (rad).

        Returns
        -------
        numpy.ndarray, shape (6, 7)
            Rows ``[v; omega]``: TCP linear velocity (m/s) and angular velocity (rad/s) in the
            base frame per unit joint velocity (rad/s).
        """
        q = self.check_vector(q)
        return pin.computeFrameJacobian(self.model, self.data, q, self.tcp_frame_id,
                                        pin.LOCAL_WORLD_ALIGNED).copy()

    def tcp_velocity(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """TCP linear velocity ``J_v(q) dq``.

        Parameters
        ----------
        q, dq : numpy.ndarray, shape (7,)
            Joint configuration (rad) and velocity (rad/s).

        Returns
        -------
        numpy.ndarray, shape (3,)
            TCP linear velocity in the base frame (m/s).
        """
        dq = self.check_vector(dq, "dq")
        return self.jacobian(q)[:3] @ dq

    def tcp_acceleration(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Classical TCP linear acceleration ``J_v q̈ + J̇_v q̇``.

        This is the second time derivative of the TCP position (not the spatial acceleration,
        which omits the ``omega x v`` term).

        Parameters
        ----------
        q, dq, ddq : numpy.ndarray, shape (7,)
            Joint configuration (rad), velocity (rad/s) and acceleration (rad/s^2).

        Returns
        -------
        numpy.ndarray, shape (3,)
            TCP linear acceleration in the base frame (m/s^2).
        """
        q = self.check_vector(q)
        dq = self.check_vector(dq, "dq")
        ddq = self.check_vector(ddq, "ddq")
        pin.forwardKinematics(self.model, self.data, q, dq, ddq)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.tcp_frame_id,
                                                pin.LOCAL_WORLD_ALIGNED)
        return acc.linear.copy()

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Joint torques ``M(q) q̈ + C(q, q̇) q̇ + g(q)`` by recursive Newton–Euler.

        Parameters
        ----------
        q, dq, ddq : numpy.ndarray, shape (7,)
            Joint configuration (rad), velocity (rad/s) and acceleration (rad/s^2).

        Returns
        -------
        numpy.ndarray, shape (7,)
            Joint torques (N m), gravity along -z at 9.81 m/s^2.
        """
        q = self.check_vector(q)
        dq = self.check_vector(dq, "dq")
        ddq = self.check_vector(ddq, "ddq")
        return pin.rnea(self.model, self.data, q, dq, ddq).copy()

    # -- position-level inverse kinematics ----------------------------------------------------

    def ik(self, position: np.ndarray, rotation: np.ndarray | None = None,
           q0: np.ndarray | None = None, tol: float = 1e-6, max_iter: int = 200) -> np.ndarray:
        """Joint configuration placing the TCP at a pose, within the joint position limits.

        Levenberg–Marquardt iterations on the TCP error (position, and orientation as the
        world-frame ``log3(R_target R^T)`` when ``rotation`` is given), each step projected onto
        the joint limits; the damping shrinks after a step that lowers the error and grows
        after one that does not.

        Parameters
        ----------
        position : numpy.ndarray, shape (3,)
            Target TCP position in the base frame (m).
        rotation : numpy.ndarray, shape (3, 3), optional
            Target TCP orientation; None constrains the position only.
        q0 : numpy.ndarray, shape (7,), optional
            Initial guess (rad); default :attr:`q_neutral`.
        tol : float
            Convergence threshold on the position error (m) and orientation error (rad).
        max_iter : int
            Maximum number of iterations.

        Returns
        -------
        numpy.ndarray, shape (7,)
            Joint configuration (rad) within ``[q_min, q_max]``.

        Raises
        ------
        InvalidConfigurationError
            On malformed inputs.
        UnreachableTargetError
            If the error is still above ``tol`` after ``max_iter`` iterations.
        """
        p_target = self.check_vector(position, "position", 3)
        R_target = None if rotation is None else self.check_rotation(rotation)
        q = self.q_neutral.copy() if q0 is None else self.check_vector(q0, "q0").copy()
        if not (tol > 0 and max_iter >= 1):
            raise InvalidConfigurationError(f"need tol > 0 and max_iter >= 1, got {tol}, "
                                            f"{max_iter}")
        q_min, q_max = self.limits.q_min, self.limits.q_max
        np.clip(q, q_min, q_max, out=q)
        rows = slice(0, 3) if R_target is None else slice(0, 6)

        def residual(qc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            kin = self.compute_kinematics(qc)
            e = np.empty(6)
            e[:3] = p_target - kin.position
            e[3:] = 0.0 if R_target is None else pin.log3(R_target @ kin.rotation.T)
            return e[rows], kin.jacobian[rows]

        e, J = residual(q)
        cost = e @ e
        lam = 1e-3
        for _ in range(max_iter):
            if np.all(np.abs(e) <= tol):
                return q
            # Damped normal equations (J^T J + lam I) dq = J^T e, solved in the small task space.
            JJt = J @ J.T
            dq = J.T @ solve_spd(JJt + lam * np.eye(JJt.shape[0]), e)
            q_try = np.clip(q + dq, q_min, q_max)
            e_try, J_try = residual(q_try)
            cost_try = e_try @ e_try
            if cost_try < cost:
                q, e, J, cost = q_try, e_try, J_try, cost_try
                lam = max(lam / 3.0, 1e-9)
            else:
                lam = min(lam * 4.0, 1e3)
        if np.all(np.abs(e) <= tol):
            return q
        pos_mm = 1e3 * float(np.linalg.norm(e[:3]))
        rot = float(np.linalg.norm(e[3:])) if R_target is not None else 0.0
        raise UnreachableTargetError(
            f"IK did not converge in {max_iter} iterations: remaining position error "
            f"{pos_mm:.3f} mm, orientation error {rot:.2e} rad (target outside the workspace or "
            f"joint limits? try another q0 or more iterations)"
        )
