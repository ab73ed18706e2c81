"""The batched TCP kinematics of the record equal Pinocchio's, row by row."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from executor.execution import execute
from executor.tcp_motion import BatchedTcpMotion, TcpMotion, tcp_motion
from tests.executor_helpers import QUICK, short_plan


def _states(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    lim = robot.limits
    return (rng.uniform(lim.q_min, lim.q_max, (n, 7)), rng.uniform(-lim.v_max, lim.v_max, (n, 7)),
            rng.uniform(-lim.a_max, lim.a_max, (n, 7)))


def test_batched_motion_equals_pinocchio_per_row(robot):
    q, dq, ddq = _states(robot, 500)
    plain, batched = TcpMotion(robot)(q, dq, ddq), BatchedTcpMotion(robot)(q, dq, ddq)
    for name, a, b in zip(("position", "rotation", "velocity", "acceleration"), plain, batched,
                          strict=True):
        assert a.shape == b.shape, name
        # Rounding only: the accelerations reach ~40 m/s^2 at these random states.
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * max(1.0, np.abs(a).max()),
                                   err_msg=name)


def test_batched_motion_is_the_derivative_of_its_position(robot):
    """Independent of Pinocchio: central differences along q(t) = q + dq t + ddq t^2 / 2."""
    q, dq, ddq = _states(robot, 20, seed=1)
    motion = BatchedTcpMotion(robot)
    h = 1e-4
    zero = np.zeros_like(q)
    p = [motion(q + dq * t + 0.5 * ddq * t * t, zero, zero)[0] for t in (-h, 0.0, h)]
    _, _, velocity, acceleration = motion(q, dq, ddq)
    np.testing.assert_allclose(velocity, (p[2] - p[0]) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(acceleration, (p[2] - 2 * p[1] + p[0]) / h**2, atol=2e-4)


def test_completed_rows_agree_with_the_plain_kinematics(robot, monkeypatch):
    """The same run completed by the per-row Pinocchio pass: the same log to rounding."""
    import executor.loop as loop_module

    plan = short_plan()
    batched = execute(plan, QUICK, robot=robot).log
    monkeypatch.setattr(loop_module, "tcp_motion", TcpMotion)
    plain = execute(plan, QUICK, robot=robot).log
    assert len(plain) == len(batched)
    derived = ("tcp_pos", "tcp_vel", "tcp_acc", "tcp_quat", "orientation_error",
               "tracking_error")
    for name in plain.arrays:
        if name in derived:
            np.testing.assert_allclose(batched[name], plain[name], rtol=0, atol=1e-12,
                                       err_msg=name)
        elif name not in ("qp_solve_us", "tick_us"):  # timings
            np.testing.assert_array_equal(batched[name], plain[name], err_msg=name)


def test_other_chains_take_the_plain_pass():
    model = pin.buildSampleModelHumanoid()  # a free-flyer base: not a revolute chain
    humanoid = SimpleNamespace(model=model, data=model.createData(),
                               tcp_frame_id=model.nframes - 1)
    assert not BatchedTcpMotion.supports(humanoid)
    assert type(tcp_motion(humanoid)) is TcpMotion
    with pytest.raises(ValueError, match="serial chain"):
        BatchedTcpMotion(humanoid)


def test_the_panda_takes_the_batched_pass(robot):
    assert type(tcp_motion(robot)) is BatchedTcpMotion
