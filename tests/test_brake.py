"""The brake is safe by construction: from any state near any limit, its commands stay within
the position, velocity, acceleration, jerk and torque limits (Hypothesis draws the states)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from executor.brake import BRAKE_FRACTION, JointBrake
from executor.faults import Watchdog
from executor.joint_control import JointTorqueControl
from executor.sim import PandaSim

DT = 1e-3


def test_brake_matches_the_time_optimal_stop():
    """From v0 at zero acceleration the jerk-limited stop lasts v0/a + a/j, covering v0 T / 2."""
    a_max, j_max = np.array([10.0, 7.5]), np.array([5000.0, 3750.0])
    v0 = np.array([2.0, 0.0])
    brake = JointBrake(np.full(2, -10.0), np.full(2, 10.0), a_max, j_max, DT)
    brake.start(np.zeros(2), v0, np.zeros(2))
    assert brake.fraction == BRAKE_FRACTION
    states = []
    while not brake.done and len(states) < 1000:
        states.append(brake.step())
    q, dq, dq_next = (np.array(x) for x in zip(*states, strict=True))
    a, j = BRAKE_FRACTION * a_max[0], BRAKE_FRACTION * j_max[0]
    duration = v0[0] / a + a / j
    assert brake.duration == pytest.approx(duration, rel=1e-9)
    assert (len(states) - 1) * DT == pytest.approx(duration, abs=DT)
    np.testing.assert_allclose(q[0], 0.0)
    np.testing.assert_allclose(dq[0], v0)
    # Positions are the velocities integrated as the plant integrates them (each tick moves by
    # the velocity it ends with): the continuous v0 T / 2 less half a tick's travel.
    np.testing.assert_allclose(q[1:] - q[:-1], dq[1:] * DT, atol=1e-15)
    assert q[-1, 0] == pytest.approx(v0[0] * duration / 2 - v0[0] * DT / 2, abs=1e-6)
    np.testing.assert_allclose(dq[-1], 0.0, atol=1e-12)
    acc = (dq_next - dq) / DT
    assert np.all(np.abs(acc) <= BRAKE_FRACTION * a_max * (1 + 1e-9))


def test_brake_uses_the_full_limits_only_where_the_fraction_would_cross_a_limit():
    a_max, j_max = np.array([10.0]), np.array([5000.0])
    # 2 rad/s with 0.21 rad to go: 0.8 a_max needs 0.25 rad, the full limits 0.2 + ramp.
    brake = JointBrake(np.array([-1.0]), np.array([0.21]), a_max, j_max, DT)
    brake.start([0.0], [2.0], [0.0])
    assert brake.fraction == 1.0
    q = [brake.step()[0][0] for _ in range(int(brake.duration / DT) + 2)]
    assert max(q) <= 0.21


def simulate_stop(robot, q0, dq0, a0, n_extra: int = 150):
    """Brake from a state with the loop's joint control on a double integrator (the model's
    own dynamics under exact computed torque): commands (accelerations, torques, position
    references) and the resulting motion."""
    lim = robot.limits
    brake = JointBrake(lim.q_min, lim.q_max, lim.a_max, lim.j_max, DT)
    control = JointTorqueControl(robot, 900.0, 60.0, DT)
    a_cap = np.asarray(control.a_max)
    a0 = np.clip(a0, -a_cap, a_cap)
    control.reset(a0)
    brake.start(q0, dq0, a0)
    q, dq = np.array(q0, float), np.array(dq0, float)
    us, qs, dqs, taus, refs = [a0], [], [], [], []
    for _ in range(int(brake.duration / DT) + n_extra):
        q_ref, dq_ref, dq_next = brake.step()
        u, tau_cmd, _, _ = control.command(q.tolist(), dq.tolist(), q_ref, dq_ref, dq_next)
        dq = dq + np.asarray(u) * DT
        q = q + dq * DT
        us.append(u)
        qs.append(q)
        dqs.append(dq)
        taus.append(tau_cmd)
        refs.append(q_ref)
    return np.array(us), np.array(qs), np.array(dqs), np.array(taus), np.array(refs)


@st.composite
def near_a_limit(draw, robot_limits):
    """A joint state within reach of a position limit, moving toward it, with an acceleration
    the velocity limit can hold under the jerk limit; the other joints anywhere, slower."""
    lim = robot_limits
    j = draw(st.integers(0, 6))
    upper = draw(st.booleans())
    sign = 1.0 if upper else -1.0
    speed = draw(st.floats(0.0, 1.0)) * lim.v_max[j]
    cap = np.sqrt(2 * lim.j_max[j] * max(lim.v_max[j] - speed, 0.0))
    acc = draw(st.floats(-1.0, 1.0)) * min(lim.a_max[j], cap)
    rest = np.array([draw(st.floats(0.1, 0.9)) for _ in range(7)])
    q = lim.q_min + rest * (lim.q_max - lim.q_min)
    dq = np.array([draw(st.floats(-0.3, 0.3)) for _ in range(7)]) * lim.v_max
    a = np.array([draw(st.floats(-0.3, 0.3)) for _ in range(7)]) * lim.a_max
    dq[j], a[j] = sign * speed, sign * acc
    gap = draw(st.floats(0.0, 0.4))
    return j, upper, q, dq, a, gap


@settings(max_examples=150, deadline=None, derandomize=True)
@given(data=st.data())
def test_brake_from_random_states_near_every_limit_stays_within_all_limits(robot, data):
    lim = robot.limits
    j, upper, q, dq, a, gap = data.draw(near_a_limit(lim))
    dog = Watchdog(lim, 0.02, DT, BRAKE_FRACTION)
    # Place the joint where the watchdog just lets it through, plus the drawn gap: the states
    # the brake can start from in the loop (a fault is raised closer than that).
    reach = abs(dog.stop_position(j, 0.0, dq[j]))
    q[j] = (lim.q_max[j] - reach - gap) if upper else (lim.q_min[j] + reach + gap)
    if not lim.q_min[j] < q[j] < lim.q_max[j]:
        return  # no such state: the limit is closer than a stop from this speed
    us, qs, dqs, taus, _ = simulate_stop(robot, q, dq, a)
    tol = 1 + 1e-9
    assert np.all(np.abs(us) <= lim.a_max * tol)                                 # acceleration
    assert np.all(np.abs(np.diff(us, axis=0)) <= lim.j_max * DT * tol)           # jerk
    assert np.all(np.abs(dqs) <= np.maximum(lim.v_max, np.abs(dq)) * tol)        # velocity
    assert np.all(qs >= lim.q_min) and np.all(qs <= lim.q_max)                   # position
    assert np.all(np.abs(taus) <= lim.tau_max * tol)                             # torque
    np.testing.assert_allclose(dqs[-1], 0.0, atol=1e-3)                          # at rest


@settings(max_examples=60, deadline=None, derandomize=True)
@given(data=st.data())
def test_brake_from_any_state_keeps_acceleration_jerk_and_torque(robot, data):
    """Even from states no watchdog would let through (too close to a limit, faster than the
    velocity limit) the commands keep the acceleration, jerk and torque limits and come to
    rest; positions may then cross the limit, but the position command never does."""
    lim = robot.limits
    j, upper, q, dq, a, gap = data.draw(near_a_limit(lim))
    q[j] = lim.q_max[j] - 0.1 * gap if upper else lim.q_min[j] + 0.1 * gap
    dq[j] *= data.draw(st.floats(1.0, 1.5))
    us, qs, dqs, taus, refs = simulate_stop(robot, q, dq, a)
    tol = 1 + 1e-9
    assert np.all(np.abs(us) <= lim.a_max * tol)
    assert np.all(np.abs(np.diff(us, axis=0)) <= lim.j_max * DT * tol)
    assert np.all(np.abs(taus) <= lim.tau_max * tol)
    assert np.all(refs >= lim.q_min) and np.all(refs <= lim.q_max)
    # Slowing down all along: beyond its start the speed never grows past the start speed.
    assert np.all(np.abs(dqs) <= np.maximum(np.abs(dq), lim.v_max) * tol + lim.a_max * DT)


@settings(max_examples=6, deadline=None, derandomize=True)
@given(data=st.data())
def test_brake_in_the_simulator_stays_within_all_limits(robot, data):
    """The same, closed-loop on PyBullet: the executed accelerations and jerks (velocity
    differences) and the applied torques."""
    lim = robot.limits
    j, upper, q, dq, a, gap = data.draw(near_a_limit(lim))
    dog = Watchdog(lim, 0.02, DT, BRAKE_FRACTION)
    reach = abs(dog.stop_position(j, 0.0, dq[j]))
    q[j] = (lim.q_max[j] - reach - gap) if upper else (lim.q_min[j] + reach + gap)
    if not lim.q_min[j] < q[j] < lim.q_max[j]:
        return
    brake = JointBrake(lim.q_min, lim.q_max, lim.a_max, lim.j_max, DT)
    control = JointTorqueControl(robot, 900.0, 60.0, DT)
    a = np.clip(a, -np.asarray(control.a_max), control.a_max)
    control.reset(a)
    brake.start(q, dq, a)
    with PandaSim(robot.urdf_path, robot.joint_names) as sim:
        sim.reset(q, dq)
        qs, dqs, taus = [], [], []
        for _ in range(int(brake.duration / DT) + 150):
            q_now, dq_now = sim.state()
            q_ref, dq_ref, dq_next = brake.step()
            _, _, tau, _ = control.command(q_now, dq_now, q_ref, dq_ref, dq_next)
            sim.step(tau)
            qs.append(q_now)
            dqs.append(dq_now)
            taus.append(tau)
    qs, dqs, taus = np.array(qs), np.array(dqs), np.array(taus)
    # The first difference is from the drawn acceleration (the state had no history).
    ddq = np.diff(dqs, axis=0) / DT
    assert np.all(np.abs(ddq) <= lim.a_max * (1 + 1e-5))
    assert np.all(np.abs(np.diff(ddq, axis=0)[1:]) / DT <= lim.j_max * (1 + 1e-5))
    assert np.all(qs >= lim.q_min) and np.all(qs <= lim.q_max)
    assert np.all(np.abs(taus) <= lim.tau_max)
    assert np.abs(dqs[-1]).max() < 1e-2  # at rest, up to the feedback settling
