"""The stateful differential-IK controller in closed loop (kinematic plant q += dq dt)."""

import numpy as np
import pinocchio as pin
import pytest

from controllers import (
    SUPPORTED_SOLVERS,
    DiffIKController,
    IKSettings,
    InvalidConfigurationError,
    PandaModel,
    UnknownSolverError,
)


@pytest.fixture(scope="module")
def robot():
    return PandaModel()


def smooth_circle(p0, t, radius=0.08, freq=0.5, ramp=1.0):
    """Horizontal circle through p0 whose phase starts with zero velocity and acceleration."""
    w = 2 * np.pi * freq
    if t < ramp:
        s = t / ramp
        phase, rate = w * ramp * (s**3 - 0.5 * s**4), w * (3 * s**2 - 2 * s**3)
    else:
        phase, rate = w * (t - 0.5 * ramp), w
    pos = p0 + radius * np.array([np.sin(phase), 1 - np.cos(phase), 0.0])
    vel = radius * rate * np.array([np.cos(phase), np.sin(phase), 0.0])
    return pos, vel


def run(robot, ctrl, n_steps, reference, q0=None):
    q = robot.q_neutral.copy() if q0 is None else q0.copy()
    ctrl.reset(q)
    qs, dqs, results = [q], [], []
    for k in range(n_steps):
        pos, vel = reference(k * ctrl.settings.dt)
        res = ctrl.step(q, pos, vel)
        q = res.q_next
        qs.append(q)
        dqs.append(res.dq)
        results.append(res)
    return np.array(qs), np.array(dqs), results


@pytest.mark.parametrize("solver", SUPPORTED_SOLVERS)
def test_tracks_a_smooth_circle_and_holds_orientation(robot, solver):
    ctrl = DiffIKController(robot, IKSettings(solver=solver))
    p0, R0 = robot.fk(robot.q_neutral)
    n = 1500 if solver != "osqp" else 400
    qs, _, results = run(robot, ctrl, n, lambda t: smooth_circle(p0, t))
    for k in range(0, n, 50):
        # position_error is the error before each step, checked against forward kinematics.
        pos, _ = smooth_circle(p0, k * ctrl.settings.dt)
        assert results[k].position_error == pytest.approx(
            np.linalg.norm(pos - robot.fk(qs[k])[0]), abs=1e-12)
        assert results[k].status == "ok"
    assert max(r.position_error for r in results) < 2e-4
    assert np.linalg.norm(pin.log3(R0 @ robot.fk(qs[-1])[1].T)) < 1e-4


def test_solvers_give_the_same_closed_loop(robot):
    p0, _ = robot.fk(robot.q_neutral)
    runs = [run(robot, DiffIKController(robot, IKSettings(solver=s)), 200,
                lambda t: smooth_circle(p0, t, freq=2.0, ramp=0.05))[1]
            for s in SUPPORTED_SOLVERS]
    for dqs in runs[1:]:
        np.testing.assert_allclose(dqs, runs[0], atol=1e-6)


def test_large_error_converges_within_limits(robot):
    # A 0.42 m / 86 deg step: the square-root feedback law closes it without ringing while the
    # velocity, acceleration and position limits hold at every period.
    lim = robot.limits
    settings = IKSettings(velocity_scale=0.8, acceleration_scale=0.5)
    ctrl = DiffIKController(robot, settings)
    q_start = robot.q_neutral.copy()
    q_start[0] = 2.0
    q_goal = q_start.copy()
    q_goal[0] = lim.q_max[0] + 0.6
    p_goal, R_goal = robot.fk(q_goal)
    q = q_start.copy()
    ctrl.reset(q)
    qs, dqs, errors = [q], [], []
    for _ in range(1500):
        res = ctrl.step(q, p_goal, None, R_goal)
        q = res.q_next
        qs.append(q)
        dqs.append(res.dq)
        errors.append(res.position_error)
    qs, dqs = np.array(qs), np.array(dqs)
    assert np.all(qs >= lim.q_min) and np.all(qs <= lim.q_max)
    assert np.all(np.abs(dqs) <= settings.velocity_scale * lim.v_max + 1e-9)
    acc = np.diff(np.vstack([np.zeros(7), dqs]), axis=0) / settings.dt
    assert np.all(np.abs(acc) <= settings.acceleration_scale * lim.a_max * (1 + 1e-6))
    assert errors[-1] < 1e-4
    assert np.linalg.norm(pin.log3(R_goal @ robot.fk(q)[1].T)) < 1e-4
    # No limit cycle: once within 1 mm, the error stays within 1 mm.
    first = next(k for k, e in enumerate(errors) if e < 1e-3)
    assert max(errors[first:]) < 1e-3


def test_reset_velocity_is_the_reference_of_the_acceleration_limit(robot):
    settings = IKSettings()
    ctrl = DiffIKController(robot, settings)
    step = robot.limits.a_max * settings.dt
    dq0 = np.full(7, 0.5)
    ctrl.reset(robot.q_neutral, dq0)
    res = ctrl.step(robot.q_neutral, robot.fk(robot.q_neutral)[0])
    # Holding still wants dq ~ 0, but the command can only move a_max dt away from dq0.
    assert np.all(np.abs(res.dq - dq0) <= step + 1e-12)
    assert np.any(np.isclose(res.dq, dq0 - step, atol=1e-12))
    np.testing.assert_allclose(res.q_next, robot.q_neutral + res.dq * settings.dt)
    np.testing.assert_allclose(ctrl.previous_command, res.dq)
    # Without dq the reference is rest: holding still is then exactly feasible.
    ctrl.reset(robot.q_neutral)
    res = ctrl.step(robot.q_neutral, robot.fk(robot.q_neutral)[0])
    np.testing.assert_allclose(res.dq, 0.0, atol=1e-9)


def test_tracks_a_rotating_orientation_target(robot):
    ctrl = DiffIKController(robot)
    p0, R0 = robot.fk(robot.q_neutral)
    q = robot.q_neutral.copy()
    ctrl.reset(q)
    rate = 0.5  # rad/s about the base z axis
    for k in range(1000):
        t = k * ctrl.settings.dt
        ramp = min(t / 0.2, 1.0)  # start at zero angular velocity
        angle = rate * (t - 0.1) if t >= 0.2 else rate * t * t / 0.4
        R_t = pin.exp3(np.array([0.0, 0.0, angle])) @ R0
        q = ctrl.step(q, p0, None, R_t, np.array([0.0, 0.0, rate * ramp])).q_next
    pos, rot = robot.fk(q)
    assert np.linalg.norm(pin.log3(R_t @ rot.T)) < 1e-3
    np.testing.assert_allclose(pos, p0, atol=1e-4)


def test_singular_configuration_gets_damped_and_stays_bounded(robot):
    ctrl = DiffIKController(robot)
    q = np.array([0.0, 0.3, 0.0, -0.0698, 0.0, 0.4, 0.0])  # elbow nearly straight
    ctrl.reset(q)
    # Pull the TCP further out along the arm: the damping grows, commands stay finite.
    far = robot.fk(q)[0] * 1.5
    for _ in range(200):
        res = ctrl.step(q, far)
        q = res.q_next
        assert np.all(np.isfinite(res.dq))
        assert np.all(np.abs(res.dq) <= robot.limits.v_max + 1e-9)
    assert ctrl.damping_task.value > 10 * ctrl.settings.damping


@pytest.mark.parametrize("kwargs", [dict(dt=0.0), dict(dt=-1e-3), dict(velocity_scale=1.5),
                                    dict(acceleration_scale=0.0), dict(posture_weight=-1.0),
                                    dict(position_gain=2000.0), dict(damping=float("nan"))])
def test_bad_settings(kwargs):
    with pytest.raises(InvalidConfigurationError):
        IKSettings(**kwargs)


def test_unknown_solver_setting():
    with pytest.raises(UnknownSolverError):
        IKSettings(solver="cvxopt_nonexistent")


def test_bad_inputs_raise(robot):
    ctrl = DiffIKController(robot)
    p0, _ = robot.fk(robot.q_neutral)
    with pytest.raises(InvalidConfigurationError, match="reset"):
        ctrl.step(robot.q_neutral, p0)
    ctrl.reset(robot.q_neutral)
    q_nan = robot.q_neutral.copy()
    q_nan[2] = np.nan
    cases = [
        dict(q=q_nan, target_position=p0),
        dict(q=np.zeros(6), target_position=p0),
        dict(q=robot.q_neutral, target_position=[0.3, np.inf, 0.5]),
        dict(q=robot.q_neutral, target_position=np.zeros(4)),
        dict(q=robot.q_neutral, target_position=p0, target_velocity=[np.nan, 0, 0]),
        dict(q=robot.q_neutral, target_position=p0, target_rotation=np.ones((3, 3))),
        dict(q=robot.q_neutral, target_position=p0, target_rotation=-np.eye(3)),
        dict(q=robot.q_neutral, target_position=p0, target_angular_velocity=np.zeros(2)),
    ]
    for case in cases:
        with pytest.raises(InvalidConfigurationError):
            ctrl.step(**case)
    with pytest.raises(InvalidConfigurationError):
        ctrl.reset(q_nan)
    # A failed step leaves the controller usable.
    assert np.all(np.isfinite(ctrl.step(robot.q_neutral, p0).dq))
