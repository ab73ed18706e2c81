"""Completing a run's record after the loop: the fields that follow from the recorded ticks."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from executor.prepare import RunSetup
from executor.runlog import TRACK, RunRecorder


def complete_record(rec: RunRecorder, setup: RunSetup, n_settle: int) -> None:
    """Fill the fields that follow from the recorded ticks, after the run.

    Time; the plan reference (each tick's reference tick, its velocity and acceleration while
    tracking); the tracking error; the executed TCP velocity ``J q'``, acceleration
    ``J q'' + J' q'`` and orientation from the recorded ``q``, ``q'``, ``q''``; the
    orientation's quaternion and angle to the target. The kinematics take one Pinocchio pass
    per tick (nothing batches them over configurations), but in a tight loop those calls were
    measured at about half their cost inside the control loop, where the simulator, the QP and
    ruckig run in between.
    """
    n = rec.n
    if n == 0:
        return
    ref, robot = setup.reference, setup.robot
    k = np.arange(n) - n_settle  # reference tick (negative while settling)
    rec.t[:n] = k * ref.dt
    kr = np.clip(k, 0, ref.n_steps - 1)
    rec.ref_pos[:n] = ref.position[kr]
    track = rec.phase[:n] == TRACK
    rec.ref_vel[:n][track] = ref.velocity[kr[track]]
    rec.ref_acc[:n][track] = ref.acceleration[kr[track]]
    rec.tracking_error[:n] = np.linalg.norm(rec.tcp_pos[:n] - rec.ref_pos[:n], axis=1)
    model, data, tcp = robot.model, robot.data, robot.tcp_frame_id
    world = pin.LOCAL_WORLD_ALIGNED
    rotations = np.empty((n, 3, 3))
    velocity, acceleration = rec.tcp_vel, rec.tcp_acc
    for i, (q, dq, ddq) in enumerate(zip(rec.q[:n], rec.dq[:n], rec.ddq[:n], strict=True)):
        pin.forwardKinematics(model, data, q, dq, ddq)
        rotations[i] = pin.updateFramePlacement(model, data, tcp).rotation
        velocity[i] = pin.getFrameVelocity(model, data, tcp, world).linear
        acceleration[i] = pin.getFrameClassicalAcceleration(model, data, tcp, world).linear
    executed = Rotation.from_matrix(rotations)
    if setup.rotations is None:
        # Without a planned orientation the QP holds the starting one.
        target = Rotation.from_matrix(robot.fk(setup.q_start)[1])
    else:
        target = Rotation.from_matrix(setup.rotations[kr])
    rec.tcp_quat[:n] = executed.as_quat()
    rec.orientation_error[:n] = (target * executed.inv()).magnitude()


__all__ = ["complete_record"]
