"""Completing a run's record: the fields that follow from the recorded ticks.

The loop records what it measured and commanded (:data:`executor.runlog.TICK_FIELDS`); the rest
is computed here for a range of rows, during the run (a chunk at a time, so that the parts
written to disk are complete) and at its end.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from executor.prepare import RunSetup
from executor.runlog import TRACK, RunRecorder
from executor.tcp_motion import TcpMotion


def complete_rows(rec: RunRecorder, setup: RunSetup, n_settle: int, stop: int,
                  motion: TcpMotion | None = None) -> None:
    """Fill the derived fields of rows ``rec.n_completed:stop`` and advance ``n_completed``.

    Time; the plan reference (each tick's reference tick, its velocity and acceleration while
    tracking); the executed joint acceleration ``(dq[i+1] - dq[i]) / dt`` (the last row's from
    ``rec.final_dq``); the executed TCP position, velocity ``J q'``, acceleration
    ``J q'' + J' q'`` and orientation from the recorded ``q``, ``q'``, ``q''``; the tracking
    error against the plan; the orientation's angle to the target. The kinematics are
    ``motion``'s (:mod:`executor.tcp_motion`).

    Parameters
    ----------
    rec : RunRecorder
    setup : RunSetup
    n_settle : int
        Ticks of the settle phase (tick ``n_settle`` is the plan's t = 0).
    stop : int
        End of the range; ``stop <= rec.n - 1``, or ``rec.n`` once ``rec.final_dq`` is set.
    motion : TcpMotion, optional
        Default: :class:`~executor.tcp_motion.TcpMotion` of the setup's robot (one Pinocchio
        pass per row).
    """
    start = rec.n_completed
    if stop <= start:
        return
    rec.settle_codes(start, stop)
    ref, robot = setup.reference, setup.robot
    dt = ref.dt
    rows = slice(start, stop)
    k = np.arange(start, stop) - n_settle  # reference tick (negative while settling)
    rec.t[rows] = k * dt
    kr = np.clip(k, 0, ref.n_steps - 1)
    rec.ref_pos[rows] = ref.position[kr]
    track = rec.phase[rows] == TRACK
    rec.ref_vel[rows][track] = ref.velocity[kr[track]]
    rec.ref_acc[rows][track] = ref.acceleration[kr[track]]
    if stop < rec.n:
        nxt = rec.dq[start + 1:stop + 1]
    else:
        nxt = np.vstack([rec.dq[start + 1:stop], np.asarray(rec.final_dq, float)[None]])
    rec.ddq[rows] = (nxt - rec.dq[rows]) / dt
    motion = TcpMotion(robot) if motion is None else motion
    rec.tcp_pos[rows], rotations, rec.tcp_vel[rows], rec.tcp_acc[rows] = motion(
        rec.q[rows], rec.dq[rows], rec.ddq[rows])
    rec.tracking_error[rows] = np.linalg.norm(rec.tcp_pos[rows] - rec.ref_pos[rows], axis=1)
    executed = Rotation.from_matrix(rotations)
    target = (Rotation.from_matrix(setup.hold_rotation) if setup.rotations is None
              else Rotation.from_matrix(setup.rotations[kr]))
    rec.tcp_quat[rows] = executed.as_quat()
    rec.orientation_error[rows] = (target * executed.inv()).magnitude()
    rec.n_completed = stop


__all__ = ["complete_rows"]
