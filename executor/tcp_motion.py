"""The executed TCP motion of recorded rows: pose, velocity ``J q'``, acceleration
``J q'' + J' q'``.

:class:`TcpMotion` takes one Pinocchio pass per row (the reference); :class:`BatchedTcpMotion`
computes the same quantities for all rows at once with numpy, for a serial chain of revolute
joints about their local x, y or z axis (the Panda), by the usual forward recursion of the
rigid-body velocities in the base frame (no gravity: the classical acceleration of the TCP). At
the size of a log chunk (thousands of rows) a row costs it a fraction of a Pinocchio call from
Python; both agree to rounding (tests/test_tcp_motion.py). docs/design.md, "Executor:
reliability and speed, measured", has the measurements.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from controllers.panda import PandaModel

_forward_kinematics, _frame_placement = pin.forwardKinematics, pin.updateFramePlacement
_frame_velocity, _frame_acceleration = pin.getFrameVelocity, pin.getFrameClassicalAcceleration
# Joint type -> (axis, the two other axes in cyclic order): R_k(theta) maps e_i to
# cos e_i + sin e_j and e_j to -sin e_i + cos e_j.
_REVOLUTE = {"JointModelRX": (0, 1, 2), "JointModelRY": (1, 2, 0), "JointModelRZ": (2, 0, 1)}


class TcpMotion:
    """TCP pose, velocity and classical acceleration per row, one Pinocchio pass each.

    Parameters
    ----------
    robot : PandaModel
        The model and its TCP frame.
    """

    def __init__(self, robot: PandaModel) -> None:
        self.model, self.data, self.tcp = robot.model, robot.data, robot.tcp_frame_id

    def __call__(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(position (n, 3) m, rotation (n, 3, 3), velocity (n, 3) m/s, acceleration (n, 3)
        m/s^2)`` of the TCP in the base frame at the rows of ``q``, ``dq``, ``ddq`` (n, 7)."""
        model, data, tcp = self.model, self.data, self.tcp
        world = pin.LOCAL_WORLD_ALIGNED
        n = len(q)
        placements = np.empty((n, 4, 4))
        velocity, acceleration = np.empty((n, 3)), np.empty((n, 3))
        for j, (qj, vj, aj) in enumerate(zip(q, dq, ddq, strict=True)):
            _forward_kinematics(model, data, qj, vj, aj)
            placements[j] = _frame_placement(model, data, tcp).homogeneous
            velocity[j] = _frame_velocity(model, data, tcp, world).linear
            acceleration[j] = _frame_acceleration(model, data, tcp, world).linear
        return placements[:, :3, 3], placements[:, :3, :3], velocity, acceleration


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise ``a x b`` of (n, 3) arrays (np.cross costs more in its axis handling)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


class BatchedTcpMotion(TcpMotion):
    """:class:`TcpMotion` for all rows at once (serial revolute chains; see :meth:`supports`).

    With ``R``, ``o`` the orientation and origin of a joint's body, ``w``, ``al`` its angular
    velocity and acceleration, and ``v``, ``a`` the velocity and acceleration of its origin,
    all in the base frame, the child joint ``i`` at ``r = R p_i`` from the origin (``p_i`` its
    placement's translation) is a point of the parent body:

    ``v_i = v + w x r``, ``a_i = a + al x r + w x (w x r)``,
    ``w_i = w + z_i dq_i``, ``al_i = al + z_i ddq_i + w x z_i dq_i``,

    with ``z_i`` the joint's axis in the base frame; the TCP is such a point of the last body.
    """

    def __init__(self, robot: PandaModel) -> None:
        if not self.supports(robot):
            raise ValueError("BatchedTcpMotion needs a serial chain of revolute x/y/z joints "
                             "up to the TCP frame")
        super().__init__(robot)
        model = robot.model
        frame = model.frames[robot.tcp_frame_id]
        self._joints = [(model.jointPlacements[i].rotation.copy(),
                         model.jointPlacements[i].translation.copy(),
                         _REVOLUTE[model.joints[i].shortname()], model.joints[i].idx_q)
                        for i in range(1, frame.parentJoint + 1)]
        self._tcp_rotation = frame.placement.rotation.copy()
        self._tcp_translation = frame.placement.translation.copy()

    @staticmethod
    def supports(robot: PandaModel) -> bool:
        """Whether the joints up to the TCP frame form a serial chain of x/y/z revolutes."""
        model = robot.model
        last = model.frames[robot.tcp_frame_id].parentJoint
        return all(model.parents[i] == i - 1 and model.joints[i].shortname() in _REVOLUTE
                   for i in range(1, last + 1))

    def __call__(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = len(q)
        # R as (3 n, 3): one matrix product rotates all rows (a stacked matmul would loop).
        R = np.tile(np.eye(3), (n, 1))
        o, w, al, v, a = (np.zeros((n, 3)) for _ in range(5))
        for rotation, translation, (k, i, j), idx in self._joints:
            r = (R @ translation).reshape(n, 3)
            o = o + r
            wr = _cross(w, r)
            a = a + _cross(al, r) + _cross(w, wr)
            v = v + wr
            R = R @ rotation
            z = R[:, k].reshape(n, 3)
            wz = z * dq[:, idx, None]
            al = al + z * ddq[:, idx, None] + _cross(w, wz)
            w = w + wz
            angle = q[:, idx]
            c = np.repeat(np.cos(angle), 3)[:, None]  # per row of R
            s = np.repeat(np.sin(angle), 3)[:, None]
            ei, ej = R[:, i, None], R[:, j, None]
            R[:, [i, j]] = np.hstack([c * ei + s * ej, c * ej - s * ei])
        r = (R @ self._tcp_translation).reshape(n, 3)
        wr = _cross(w, r)
        return (o + r, (R @ self._tcp_rotation).reshape(n, 3, 3), v + wr,
                a + _cross(al, r) + _cross(w, wr))


def tcp_motion(robot: PandaModel) -> TcpMotion:
    """:class:`BatchedTcpMotion` where it :meth:`~BatchedTcpMotion.supports` the model, else
    :class:`TcpMotion`."""
    return BatchedTcpMotion(robot) if BatchedTcpMotion.supports(robot) else TcpMotion(robot)


__all__ = ["BatchedTcpMotion", "TcpMotion", "tcp_motion"]
