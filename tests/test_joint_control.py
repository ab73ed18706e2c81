"""Joint control: the commanded acceleration stays within the limits whatever is asked."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from executor.joint_control import COMMAND_MARGIN, JointTorqueControl

DT = 1e-3
unit = st.floats(-1.0, 1.0, allow_nan=False)
vectors = st.lists(unit, min_size=7, max_size=7)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(q=vectors, dq=vectors, q_ref=vectors, dq_ref=vectors, dq_next=vectors, prev=vectors,
       over=st.floats(0.0, 1.2))
def test_commands_keep_acceleration_jerk_velocity_and_torque_limits(robot, q, dq, q_ref,
                                                                     dq_ref, dq_next, prev,
                                                                     over):
    lim = robot.limits
    keep = 1.0 - COMMAND_MARGIN
    centre, half = 0.5 * (lim.q_min + lim.q_max), 0.5 * (lim.q_max - lim.q_min)
    q = centre + 0.9 * half * np.array(q)
    q_ref = q + 0.05 * np.array(q_ref)
    dq = over * lim.v_max * np.array(dq)  # up to 20 % beyond the velocity limit
    dq_ref = lim.v_max * np.array(dq_ref)
    dq_next = lim.v_max * np.array(dq_next)
    control = JointTorqueControl(robot, 900.0, 60.0, DT)
    u_prev = keep * lim.a_max * np.array(prev)
    control.reset(u_prev)
    u, tau_cmd, tau, limited = control.command(q.tolist(), dq.tolist(), q_ref.tolist(),
                                               dq_ref.tolist(), dq_next.tolist())
    u = np.array(u)
    tol = 1e-9
    assert np.all(np.abs(u) <= keep * lim.a_max + tol)
    assert np.all(np.abs(u - u_prev) <= keep * lim.j_max * DT + tol) or \
        control.n_torque_limited == 1  # the torque limits come first
    # Within the velocity limit after the step; or returning toward it; or (an acceleration
    # still pushing outward, which the jerk limit cannot reverse at once) turning as fast as
    # the jerk limit allows.
    v_next = dq + u * DT
    inside = np.abs(v_next) <= keep * lim.v_max + tol
    returning = np.abs(v_next) < np.abs(dq)
    jdt, a = keep * lim.j_max * DT, keep * lim.a_max
    turning = np.where(v_next > 0, np.isclose(u, np.maximum(-a, u_prev - jdt)),
                       np.isclose(u, np.minimum(a, u_prev + jdt)))
    assert np.all(inside | returning | turning | (control.n_torque_limited == 1))
    assert np.all(np.abs(tau_cmd) <= lim.tau_max * (1 + 1e-9))
    np.testing.assert_array_equal(tau, np.clip(tau_cmd, -lim.tau_max, lim.tau_max))
    np.testing.assert_allclose(tau_cmd, robot.inverse_dynamics(q, dq, u), atol=1e-9)
    # The command is what was asked for wherever that was within the limits.
    want = ((dq_next - dq_ref) / DT + 900.0 * (q_ref - q) + 60.0 * (dq_ref - dq))
    if not limited:
        np.testing.assert_allclose(u, want, rtol=1e-12, atol=1e-12)


def test_an_unlimited_command_is_exact_computed_torque(robot):
    control = JointTorqueControl(robot, 900.0, 60.0, DT)
    q = robot.q_neutral.copy()
    q_ref = q + 1e-4
    dq, dq_ref, dq_next = np.zeros(7), np.full(7, 0.01), np.full(7, 0.011)
    u, tau_cmd, tau, limited = control.command(q.tolist(), dq.tolist(), q_ref.tolist(),
                                               dq_ref.tolist(), dq_next.tolist())
    want = (dq_next - dq_ref) / DT + 900.0 * (q_ref - q) + 60.0 * (dq_ref - dq)
    assert not limited and control.n_limited == 0
    np.testing.assert_allclose(u, want, rtol=1e-14)
    np.testing.assert_allclose(tau, robot.inverse_dynamics(q, dq, want), rtol=1e-12)


def test_a_nan_reference_stays_nan_for_the_plant_to_refuse(robot):
    control = JointTorqueControl(robot, 900.0, 60.0, DT)
    q = robot.q_neutral.tolist()
    q_ref = list(q)
    q_ref[2] = math.nan
    u, _, tau, _ = control.command(q, [0.0] * 7, q_ref, [0.0] * 7, [0.0] * 7)
    assert math.isnan(u[2]) and not all(map(math.isfinite, tau))


def test_a_torque_the_box_cannot_hold_is_cut_by_the_torque_qp(robot):
    """Every joint decelerating at full rate from speed, in a stretched-out pose: 31 % more
    torque than some joint has (found by search). The command is the acceleration nearest the
    asked one whose torque is within the limits."""
    lim = robot.limits
    control = JointTorqueControl(robot, 900.0, 60.0, DT)
    q = np.array([1.78, -1.595, -0.575, -0.568, 2.791, 1.556, -0.471])
    dq = np.array([-1.462, -2.125, -0.492, 1.739, -1.071, -2.384, -2.301])
    u_prev = -0.99 * lim.a_max * np.sign(dq)
    assert np.abs(robot.inverse_dynamics(q, dq, u_prev) / lim.tau_max).max() > 1.3
    control.reset(u_prev)
    brake = -dq / DT  # asks to stop at once: far beyond the box
    u, tau_cmd, _, limited = control.command(q.tolist(), dq.tolist(), q.tolist(),
                                             dq.tolist(), (dq + brake * DT).tolist())
    assert limited and control.n_torque_limited == 1
    assert np.all(np.abs(tau_cmd) <= lim.tau_max * (1 + 1e-9))
    assert np.abs(tau_cmd).max() == pytest.approx(87.0, rel=1e-6)  # on the torque limit
    assert np.all(np.abs(u) <= lim.a_max)
