"""The friction feedforward while braking: held at its last value (docs/design.md, "Friction
feedforward while braking")."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from executor.disturbance import DISTURBANCE_FRACTION, AccelerationObserver
from executor.execution import execute
from executor.joint_control import JointTorqueControl
from executor.joint_control_fused import FusedJointTorqueControl
from executor.plant_friction import GazFriction
from executor.settings import ExecutorSettings
from tests.executor_helpers import assert_stopped_within_limits, two_metre_plan

DT = 1e-3


def _control(robot, cls):
    observer = AccelerationObserver(DT, DISTURBANCE_FRACTION * robot.limits.tau_max,
                                    delay_periods=1)
    return cls(robot, 2500.0, 100.0, DT, GazFriction(), 1000.0, observer)


def _tick(robot, rng):
    q = robot.q_neutral + rng.uniform(-0.3, 0.3, 7)
    dq = rng.uniform(-0.5, 0.5, 7)
    dq_next = dq + rng.normal(0.0, 0.05, 7)
    return q.tolist(), dq.tolist(), q.tolist(), dq.tolist(), dq_next.tolist()


def _feedforward_sent(robot, control, q, dq, tau_cmd) -> np.ndarray:
    """The torque sent less the model's torque for the acceleration sent: the feedforward (N m),
    recomputed with Pinocchio's RNEA outside the control."""
    data = robot.model.createData()
    return np.array(tau_cmd) - pin.rnea(robot.model, data, np.array(q), np.array(dq),
                                        np.array(control.sent))


@pytest.mark.parametrize("cls", [JointTorqueControl, FusedJointTorqueControl],
                         ids=["plain", "fused"])
def test_braking_sends_the_last_feedforward_until_reset(robot, cls):
    """While tracking the feedforward is the law at the reference velocity a period ahead; from
    :meth:`braking` on it is the last one sent, whatever the reference velocity does; after
    :meth:`reset` the law again."""
    control, law, rng = _control(robot, cls), GazFriction(), np.random.default_rng(3)
    last = None
    for _ in range(5):
        tick = _tick(robot, rng)
        _, tau_cmd, _, _ = control.command(*tick)
        last = law.torque(np.array(tick[4]))
        sent = _feedforward_sent(robot, control, tick[0], tick[1], tau_cmd)
        np.testing.assert_allclose(sent, last, rtol=0, atol=1e-9)
    control.braking(0.8)
    for _ in range(6):
        tick = _tick(robot, rng)
        _, tau_cmd, _, _ = control.command(*tick)
        assert not np.allclose(law.torque(np.array(tick[4])), last)  # the law has moved on
        sent = _feedforward_sent(robot, control, tick[0], tick[1], tau_cmd)
        np.testing.assert_allclose(sent, last, rtol=0, atol=1e-9)
    control.reset()
    tick = _tick(robot, rng)
    _, tau_cmd, _, _ = control.command(*tick)
    np.testing.assert_allclose(_feedforward_sent(robot, control, tick[0], tick[1], tau_cmd),
                               law.torque(np.array(tick[4])), rtol=0, atol=1e-9)


def test_a_stop_with_the_feedforward_keeps_the_limits(robot):
    """The plan that leaves the workspace, on the realistic plant with the friction feedforward,
    noise-free: its stop crossed joint 7's jerk limit (1.007x) while the feedforward followed
    the brake's falling velocity; held, every stop ratio is within its limit, and so is the
    executed jerk from the simulator's velocities alone."""
    settings = ExecutorSettings(plant="panda", settle_s=0.1, plots=False, seed=1,
                                friction_feedforward=True)
    result = execute(two_metre_plan(), settings, robot=robot)
    assert result.summary["status"] == "unreachable"
    assert_stopped_within_limits(result)
    stop = result.log.phase_mask("stop")
    dq = result.log["dq"][np.flatnonzero(stop)[0] - 2:]
    jerk = np.diff(dq, n=2, axis=0) / DT**2
    assert np.max(np.abs(jerk) / robot.limits.j_max) <= 1.0
