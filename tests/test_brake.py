"""The brake is safe by construction: from any state near any limit, its commands stay within
the position, velocity, acceleration, jerk and torque limits (Hypothesis draws the states)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from executor.brake import BRAKE_FLOOR, BRAKE_FRACTION, JointBrake
from executor.braking_box import BrakingBoxes
from executor.deficit_sensing import DeficitSensing
from executor.faults import Watchdog
from executor.joint_control import JointTorqueControl
from executor.noise_margin import estimator_noise_std, noise_margins
from executor.plants import (
    PLANT_GAINS,
    controller_deficit_step,
    controller_observer,
    controller_rate_limit,
    panda_plant,
)
from executor.sensing import DeficitKalmanFilter, make_estimator
from executor.settings import ExecutorSettings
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


def test_with_a_floor_the_stop_is_kept_only_if_the_floor_stop_also_fits():
    """Closed form: from 2 rad/s at zero acceleration a stop at acceleration a and jerk j
    covers v^2 / (2 a) + v a / (2 j) (v T / 2 with T = v / a + a / j). At 0.8 of 10 rad/s^2
    and 5000 rad/s^3: 0.2516 rad; decelerating at BRAKE_FLOOR = 0.5 of the limit: 0.4003 rad.
    With 0.3 rad to go the 0.8 stop fits and the floor's does not: with a floor the brake plans
    at the full limits (whose box the joint control does not narrow); with 0.45 rad it keeps
    0.8."""
    a_max, j_max, v = np.array([10.0]), np.array([5000.0]), 2.0

    def distance(a, j):
        return v * v / (2 * a) + v * a / (2 * j)

    assert distance(8.0, 4000.0) < 0.3 < distance(5.0, 4000.0) < 0.45
    for room, floor, expected in ((0.3, None, BRAKE_FRACTION), (0.3, BRAKE_FLOOR, 1.0),
                                  (0.45, BRAKE_FLOOR, BRAKE_FRACTION)):
        brake = JointBrake(np.array([-1.0]), np.array([room]), a_max, j_max, DT, floor)
        brake.start([0.0], [v], [0.0])
        assert brake.fraction == expected, (room, floor)
        # The stop kept is the fraction's own, whatever was checked on the way.
        a, j = brake.fraction * a_max[0], brake.fraction * j_max[0]
        assert brake.duration == pytest.approx(v / a + a / j, rel=1e-9)


def _panda_stop(robot, j, upper, speed, gap, noise, seed, rest):
    """The loop's parts on the realistic plant (identified dynamics, friction, delay, rate
    limit; encoder noise and the Kalman filter for ``noise`` > 0; the observer and its
    margins): joint ``j`` is driven toward a position limit under control (accelerating at a
    third of its limit, then 80 ms at ``speed``), so the observer has the friction it meets,
    and the brake starts where the watchdog just lets it through plus ``gap``. Returns the
    plant's positions and velocities after every step, the index of the step the brake's
    first torque acts in and the brake's start speed; None where there is no such state (the
    limit is closer than the drive from rest, or the state the drive arrived at is one the
    watchdog does not let through)."""
    settings = ExecutorSettings(plant="panda", measurement_noise_std=noise, seed=seed,
                                plots=False)
    lim = robot.limits
    kp, kd = PLANT_GAINS["panda"]
    sign = 1.0 if upper else -1.0
    a_ramp, n_cruise = lim.a_max[j] / 3.0, 80
    n_ramp = int(np.ceil(speed / (a_ramp * DT)))
    ref_v = np.concatenate([np.minimum(np.arange(1, n_ramp + 1) * a_ramp * DT, speed),
                            np.full(n_cruise, speed)]) * sign
    travel = DT * np.cumsum(ref_v)
    estimator = make_estimator(noise, settings.estimator_accel_std, DT,
                               np.random.default_rng(seed), 7,
                               controller_deficit_step(settings))
    # The loop's watchdog: under noise it trips on the worst true state the estimate allows.
    dog = Watchdog(lim, 0.02, DT, BRAKE_FRACTION, *estimator_noise_std(estimator, DT))
    reach = abs(dog.stop_position(j, 0.0, speed))
    end = (lim.q_max[j] - reach - gap) if upper else (lim.q_min[j] + reach + gap)
    q0 = lim.q_min + rest * (lim.q_max - lim.q_min)
    q0[j] = end - travel[-1]
    if not lim.q_min[j] < q0[j] < lim.q_max[j]:
        return None
    observer = controller_observer(settings, robot, DT)
    margins = noise_margins(noise, getattr(estimator, "gain", None), observer.time_constant,
                            DT)
    control = JointTorqueControl(robot, kp, kd, DT, None, controller_rate_limit(settings),
                                 observer, *margins)
    # As the loop senses: under noise the deficit filter with the friction law in its model.
    sensing = (DeficitSensing(estimator, observer, robot.model, robot.data)
               if isinstance(estimator, DeficitKalmanFilter) else None)
    applied = None

    def observe(q_true, dq_true):
        if sensing is None:
            return estimator.observe(q_true, dq_true, control.sent)
        return sensing.observe(q_true, dq_true, applied, control.sent)
    brake = JointBrake(lim.q_min, lim.q_max, lim.a_max, lim.j_max, DT, BRAKE_FLOOR)
    with panda_plant(settings, robot) as plant:
        plant.reset(q0.tolist())
        q_true, dq_true = plant.state()
        q, dq = estimator.reset(q_true, dq_true)
        qs, dqs = [], []
        q_ref = q0.copy()
        for k in range(len(ref_v)):
            dq_ref = np.zeros(7)
            dq_ref[j] = ref_v[k]
            dq_next = dq_ref.copy()
            dq_next[j] = ref_v[min(k + 1, len(ref_v) - 1)]
            _, _, tau, _ = control.command(q, dq, q_ref.tolist(), dq_ref.tolist(),
                                           dq_next.tolist())
            applied = plant.step(tau)
            q_ref = q_ref + dq_next * DT
            q_true, dq_true = plant.state()
            q, dq = observe(q_true, dq_true)
            qs.append(q_true)
            dqs.append(dq_true)
        first = len(dqs) + 1       # the step after the brake's first command (one period late)
        if not all(lim.q_min[i] <= dog.stop_position(i, q[i], dq[i]) <= lim.q_max[i]
                   for i in range(7)):
            # The drive arrived faster than asked (a joint 1 drive at 0.54 of its speed limit
            # reached 1.44 rad/s instead of 1.17): the loop's watchdog would have braked
            # earlier, from a state it lets through.
            return None
        brake.start(q, dq, control.u)
        control.braking(brake.fraction)
        start_speed = abs(dq_true[j])
        for _ in range(int(brake.duration / DT) + 150):
            q_ref_b, dq_ref_b, dq_next_b = brake.step()
            _, _, tau, _ = control.command(q, dq, q_ref_b, dq_ref_b, dq_next_b)
            applied = plant.step(tau)
            q_true, dq_true = plant.state()
            q, dq = observe(q_true, dq_true)
            qs.append(q_true)
            dqs.append(dq_true)
    return np.array(qs), np.array(dqs), first, start_speed


#: The held arm's velocity under encoder noise, per radian of noise std (1/s): at 3 mrad the
#: closed loop at rest moves its joints at up to 0.065 rad/s (measured on joint 1's slowest
#: drawn stop: 0.05-0.065 rad/s on joints 1, 2 and 6 from 25 ms after the stop to its end,
#: with or without the friction reserve; docs/design.md, "The friction's jerk at rest").
REST_JITTER_PER_NOISE = 25.0


def _assert_panda_stop_within_limits(robot, out, noise=0.0):
    lim = robot.limits
    qs, dqs, first, start_speed = out
    ddq = np.diff(dqs, axis=0) / DT            # row k: the step after the state k
    own = ddq[first - 1:]
    jerk = np.diff(ddq[first - 2:], axis=0) / DT
    tol = 1 + 1e-5
    assert np.all(np.abs(own) <= lim.a_max * tol), np.abs(own).max(axis=0) / lim.a_max
    assert np.all(np.abs(jerk) <= lim.j_max * tol), np.abs(jerk).max(axis=0) / lim.j_max
    assert np.all(np.abs(dqs) <= np.maximum(lim.v_max, start_speed) * tol)
    assert np.all(qs >= lim.q_min) and np.all(qs <= lim.q_max)
    # Not "at rest within 150 ms": measured, joint 1 of an outstretched arm under the
    # torque-rate limit overshoots its stop and swings back (0.26 rad/s left after 0.2 s;
    # docs/design.md, "Executor: brake"). It does slow down.
    assert np.abs(dqs[-1]).max() < max(0.5 * start_speed, 0.02, REST_JITTER_PER_NOISE * noise)


def _draw_panda_stop(robot, data, noise):
    """A drawn stop of :func:`_panda_stop` (joint, direction, speed, gap, the other joints,
    seed); Hypothesis discards a draw whose start would lie beyond the limit."""
    lim = robot.limits
    j = data.draw(st.integers(0, 6))
    upper = data.draw(st.booleans())
    speed = data.draw(st.floats(0.05, 0.95)) * lim.v_max[j]
    gap = data.draw(st.floats(0.0, 0.4))
    rest = np.array([data.draw(st.floats(0.2, 0.8)) for _ in range(7)])
    out = _panda_stop(robot, j, upper, speed, gap, noise, data.draw(st.integers(0, 99)), rest)
    assume(out is not None)  # no such state (the limit too close, or the watchdog's fault)
    return out


@settings(max_examples=24, deadline=None, derandomize=True, database=None)
@given(data=st.data())
def test_brake_on_the_realistic_plant_from_states_near_every_limit(robot, data):
    """The executed motion on the panda plant (the default a user gets), noise-free: from a
    joint moving toward either position limit at any speed, placed where the watchdog just
    lets it through plus up to 0.4 rad, the brake keeps the plant's positions, velocities,
    accelerations and jerks (velocity differences, from the step the brake's first torque acts
    in) within the limits, stops planned at the full limits included."""
    _assert_panda_stop_within_limits(robot, _draw_panda_stop(robot, data, 0.0))


@settings(max_examples=16, deadline=None, derandomize=True, database=None)
@given(data=st.data())
def test_brake_on_the_realistic_plant_under_noise_from_states_near_every_limit(robot, data):
    """The stops of the test above with 0.5, 1 or 3 mrad of encoder noise (the deficit filter,
    its margins, the observer reading its deficit and the friction's change reserved in the
    braking jerk box): the plant's positions (every stop stays inside its limits), velocities,
    accelerations and jerks stay within the limits."""
    noise = data.draw(st.sampled_from([5e-4, 1e-3, 3e-3]))
    _assert_panda_stop_within_limits(robot, _draw_panda_stop(robot, data, noise), noise)


def test_brake_on_the_realistic_plant_at_three_milliradians_on_the_wrist(robot):
    """Joint 6 braked toward its upper limit from 0.41 of its speed limit, 0.33 rad beyond
    where the watchdog lets it through, 3e-3 rad of noise: the draw Hypothesis found with 3
    mrad in the test above. Joint 7, at rest, met the friction's flip (its velocity through
    zero within a tick of the stop's pulse) and exceeded its jerk limit, 1.041 x, before the
    braking jerk box reserved the friction's change (docs/design.md, "Executor: brake", "The
    friction's jerk at rest")."""
    rest = np.array([0.32996205105323606, 0.4129079478607515, 0.32996205105323606,
                     0.7047566223129502, 0.32996205105323606, 0.70337, 0.70337])
    out = _panda_stop(robot, 5, True, 0.4129079478607515 * robot.limits.v_max[5],
                      0.32996205105323606, 3e-3, 87, rest)
    _assert_panda_stop_within_limits(robot, out)


@pytest.mark.parametrize("noise", [5e-4, 3e-3])
def test_brake_at_the_full_limits_under_noise_on_the_first_joint(robot, noise):
    """Joint 1 braked toward its lower limit from half its speed limit, from where the
    watchdog lets the estimate through, the other joints mid-range: a stop at the full limits
    (the limit is near), found by the test above once it drew 3 mrad too. It exceeded joint
    1's acceleration limit (1.018 x at 0.5 mrad, 1.049 x at 3 mrad): joint 3's friction near
    rest reaching joint 1 through ``(M^-1)_13`` = -26.8 1/(kg m^2) (joints 1 and 3 coaxial),
    read by the observer at the estimated velocity and late, and nothing reserved for it at
    the full limits. Within the limits (0.876 x, 0.883 x) since the brake keeps the predicted
    acceleration inside the box less a bound of that friction, and the watchdog trips on the
    worst true state so that the stop at the braking fraction this leaves fits
    (docs/design.md, "Executor: brake", "The full limits under noise")."""
    out = _panda_stop(robot, 0, False, 0.5 * robot.limits.v_max[0], 0.0, noise, 0,
                      np.full(7, 0.5))
    assert out is not None
    _assert_panda_stop_within_limits(robot, out, noise)


def test_brake_on_the_realistic_plant_with_a_milliradian_of_noise(robot):
    """Joint 2 braked toward its lower limit from 0.79 of its speed limit, placed where the
    watchdog just lets it through, 1e-3 rad of encoder noise (a stop at the full limits): a
    draw of the test above with noise, which exceeded the jerk limit on joint 6 (1.038 x at
    the stop's fourth tick) while the filter's velocity lagged the friction; within the limits
    since the filter has the deficit and the friction law in its model (docs/design.md,
    "Executor: brake", "The noisy brake")."""
    rest = np.array([0.56489, 0.5, 0.525225, 0.737732, 0.469190, 0.579024, 1.0 / 3.0])
    out = _panda_stop(robot, 1, False, 0.7904855 * robot.limits.v_max[1], 0.0, 1e-3, 14, rest)
    _assert_panda_stop_within_limits(robot, out)


def test_brake_on_the_realistic_plant_at_three_milliradians(robot):
    """Joint 7 driven toward its lower limit (asked 1.76 rad/s), 3e-3 rad of noise: it
    exceeded the jerk limit on joint 7 (1.096 x, the observer's residual as the velocity fell
    through the friction's steep part) with the filter of the sent command alone; within the
    limits with the deficit filter (docs/design.md, "Executor: brake", "The noisy brake")."""
    lim = robot.limits
    rest = np.array([0.385, 0.437, 0.765, 0.321, 0.793, 0.655, 0.416])
    out = _panda_stop(robot, 6, False, 0.6743 * lim.v_max[6], 0.2086, 3e-3, 86, rest)
    qs, dqs, first, _ = out
    ddq = np.diff(dqs, axis=0) / DT
    assert np.all(np.abs(ddq[first - 1:]) <= lim.a_max)         # the acceleration holds
    _assert_panda_stop_within_limits(robot, out)


def _acceleration_plant_stop(robot, control, w0, slope, v0, n_track=40):
    """The brake on an arm that does, one period late, what was sent less a deficit changing
    linearly in time up to 0.3 of the acceleration limits: ``a_k = c_{k-1} - w_k``, ``w_k =
    clip(w0 + slope k dt, -0.3 a_max, 0.3 a_max)`` per joint (the observer's own model of the
    arm, :mod:`executor.disturbance`). Tracks ``v0`` for ``n_track`` ticks, then
    brakes; returns the executed accelerations of the steps the brake's commands act in, the
    one before them, and the braking box."""
    lim = robot.limits
    brake = JointBrake(lim.q_min, lim.q_max, lim.a_max, lim.j_max, DT, BRAKE_FLOOR)
    q, dq = 0.5 * (lim.q_min + lim.q_max), np.array(v0, float)
    sent_prev, acc = None, []
    for k in range(n_track + 400):
        if k == n_track:
            brake.start(q, dq, control.u)
            control.braking(brake.fraction)
        if k < n_track:
            ref = (q.tolist(), list(v0), list(v0))
        else:
            ref = brake.step()
        control.command(q.tolist(), dq.tolist(), *ref)
        sent = np.array(control.sent)
        w = np.clip(np.asarray(w0) + np.asarray(slope) * k * DT, -0.3 * lim.a_max,
                    0.3 * lim.a_max)
        a = (sent if sent_prev is None else sent_prev) - w
        acc.append(a)
        dq = dq + a * DT
        q = q + dq * DT
        sent_prev = sent
    return np.array(acc[n_track:]), np.asarray(control.a_max)


def test_noise_free_brake_bounds_the_acceleration_it_predicts(robot):
    """Noise-free, a deficit changing linearly in time is extrapolated exactly over the two
    steps between its measurement and the step a command acts in: the executed acceleration
    stays within the braking box and its change within the jerk box on every joint (up to the
    two kinks of the deficit's clip), although the deficit reverses from -0.3 to +0.3 of the
    limits within 20 ms as the stop begins (as friction does where a joint's velocity crosses
    zero) and the observer's low-pass lags it; the narrowing by |z| of the noisy path lets
    the same stop exceed the acceleration limit."""
    lim = robot.limits
    kp, kd = PLANT_GAINS["panda"]
    w0 = -lim.a_max                             # clipped to -0.3 a_max until 23 ms,
    slope = 30.0 * lim.a_max                    # then +30 a_max per second up to +0.3 a_max
    v0 = 0.4 * lim.v_max
    observer = controller_observer(ExecutorSettings(plant="panda"), robot, DT)
    control = JointTorqueControl(robot, kp, kd, DT, None, None, observer)
    acc, box = _acceleration_plant_stop(robot, control, w0, slope, v0)
    keep = np.asarray(control._track[2])[:, 1] / DT   # the kept jerk box (rad/s^3)
    assert np.all(np.abs(acc[1:]) <= box * (1 + 1e-9)), np.abs(acc[1:]).max(0) / box
    assert np.all(np.abs(np.diff(acc, axis=0)) / DT <= keep * (1 + 1e-9))
    assert np.abs(acc[1:]).max(0).min() > 0.5 * lim.a_max.min()  # it does brake
    # The lag the prediction covers: the same stop through the noisy path's |z| narrowing.
    plain = JointTorqueControl(robot, kp, kd, DT, None, None, controller_observer(
        ExecutorSettings(plant="panda"), robot, DT))
    plain._predicting = False
    acc_plain, _ = _acceleration_plant_stop(robot, plain, w0, slope, v0)
    assert np.any(np.abs(acc_plain[1:]) > lim.a_max)


def test_the_noise_free_stop_reserves_the_friction_at_the_known_velocity(robot, monkeypatch):
    """A noise-free panda-plant stop reserves the friction's change in its jerk box with the
    exact reserve (no velocity band: the velocity is known), on every braking tick the observer
    has a deficit for, and stays within every limit."""
    bands = []
    cut = BrakingBoxes._within_friction_reserve

    def recording(self, u, q, dq, lo, hi, deficit=None, reserve=None):
        bands.append(None if reserve is None else reserve.band)
        return cut(self, u, q, dq, lo, hi, deficit, reserve)
    monkeypatch.setattr(BrakingBoxes, "_within_friction_reserve", recording)
    rest = np.array([0.385, 0.437, 0.765, 0.321, 0.793, 0.655, 0.416])
    out = _panda_stop(robot, 6, False, 0.3 * robot.limits.v_max[6], 0.1, 0.0, 3,
                                 rest)
    assert out is not None
    _assert_panda_stop_within_limits(robot, out)
    assert len(bands) > 10 and set(bands) == {0.0}


def test_a_narrowed_box_beyond_the_jerk_interval_is_approached_at_the_jerk_limit():
    """:func:`executor.braking_box._cut_to_change` with the kept limit: where the jerk
    interval and a narrower box do not meet, the command is the point of the jerk interval
    within the kept limits nearest the box (a brute force over a grid of that interval), so the
    sent change keeps the jerk limit whenever the kept limits allow it; without the kept limit,
    the box's bound nearer, as before."""
    from executor.braking_box import _cut_to_change
    rng = np.random.default_rng(11)
    met = 0
    for _ in range(2000):
        a_kept = float(rng.uniform(5.0, 20.0))
        a = float(rng.uniform(0.2, 1.0)) * a_kept            # the narrowed box
        jdt = float(rng.uniform(1.0, 10.0))
        rm, rp = (float(x) for x in rng.uniform(0.0, 0.3 * jdt, 2))
        d = float(rng.uniform(-3.0, 3.0)) * a_kept            # the observer's part of the change
        x = float(rng.uniform(-a_kept, a_kept))
        u, lo, hi = [x], [-np.inf], [np.inf]
        _cut_to_change(u, lo, hi, 0, x, a, jdt, rm, rp, d, a_kept)
        bottom, top = -jdt + rm - d, jdt - rp - d             # the jerk interval of u
        assert -a_kept <= u[0] <= a_kept and lo[0] <= u[0] <= hi[0]
        if top >= -a and bottom <= a:
            assert max(bottom, -a) - 1e-12 <= u[0] <= min(top, a) + 1e-12
            continue
        grid = np.linspace(max(bottom, -a_kept), min(top, a_kept), 2001)
        if grid[0] > grid[-1]:  # the jerk interval beyond the kept limits: the limit nearer
            assert u[0] == (-a_kept if top < -a_kept else a_kept)
            continue
        met += 1
        distance = np.maximum(0.0, np.maximum(-a - grid, grid - a))
        assert abs(np.interp(u[0], grid, distance) - distance.min()) <= 1e-9
        assert bottom - 1e-12 <= u[0] <= top + 1e-12           # the jerk limit kept
        u2 = [x]
        _cut_to_change(u2, [-np.inf], [np.inf], 0, x, a, jdt, rm, rp, d)
        assert u2[0] == (-a if top < -a else a)
    assert met > 200


def test_a_noisy_stop_from_the_full_box_keeps_the_jerk_limit(robot):
    """A case of the reliability suite (seed 7, case 119: a random plan at 0.5 mrad, time
    scaling off, stopped on ``unreachable``): its stop at half the limits started from a
    command at the full box, and the jump into the narrowed box crossed joint 7's jerk limit
    (1.009x). Approached at the jerk limit, every stop ratio is within its limit."""
    from bench.reliability_bench import draw_cases, random_plan
    from executor.execution import execute
    case = draw_cases(160, 7)[119]
    plan, _ = random_plan(np.random.default_rng(case["seed"]))
    settings = ExecutorSettings(settle_s=0.1, plots=False, seed=case["seed"], plant="panda",
                                measurement_noise_std=case["noise"],
                                time_scaling=case["time_scaling"])
    result = execute(plan, settings, robot=robot)
    s = result.summary
    assert s["status"] == "unreachable" and s["stop_s"] > 0
    for key in ("stop_joint_pos_peak_ratio", "stop_joint_vel_peak_ratio",
                "stop_joint_acc_peak_ratio", "stop_joint_jerk_peak_ratio",
                "stop_torque_peak_ratio"):
        assert s[key] <= 1.0, (key, s[key])
