"""The stateful differential-IK controller in closed loop (kinematic plant q += dq dt)."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import (
    SUPPORTED_SOLVERS,
    DiffIKController,
    FusedDiffIKController,
    IKResult,
    IKSettings,
    InvalidConfigurationError,
    QPInfeasibleError,
    UnknownSolverError,
    VelocityLimit,
    build_qp,
)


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


def random_state(robot, rng, near_limits):
    """A configuration (optionally within 0.05 rad of a position limit), a previous command
    inside the velocity box and a target pose and twist near the TCP."""
    lim = robot.limits
    q = rng.uniform(lim.q_min + 0.05, lim.q_max - 0.05)
    if near_limits:
        j = rng.integers(7)
        q[j] = (lim.q_max[j] - rng.uniform(0, 0.05) if rng.random() < 0.5
                else lim.q_min[j] + rng.uniform(0, 0.05))
    dq_prev = rng.uniform(-0.5, 0.5) * lim.v_max
    p, R = robot.fk(q)
    p_ref = p + rng.normal(scale=0.02, size=3)
    R_ref = pin.exp3(rng.normal(scale=0.1, size=3)) @ R
    return q, dq_prev, p_ref, R_ref, rng.normal(size=3) * 0.2, rng.normal(size=3) * 0.5


@pytest.mark.parametrize("near_limits", [False, True])
def test_controller_assembly_equals_build_qp(robot, near_limits):
    # The controller assembles its default QP in fused form (fewer array operations); the
    # generic build_qp sums the same task and limit objects term by term.
    rng = np.random.default_rng(7)
    ctrl = FusedDiffIKController(robot)
    dt = ctrl.settings.dt
    n_compared = n_infeasible = 0
    while n_compared < 25:
        q, dq_prev, p_ref, R_ref, v_ref, w_ref = random_state(robot, rng, near_limits)
        ctrl.reset(robot.q_neutral + 0.1, dq_prev)
        kin = robot.compute_kinematics(q)
        ctrl.frame_task.set_target(p_ref, R_ref, v_ref, w_ref)
        try:
            generic = build_qp(kin, ctrl.tasks, ctrl.limits, ctrl.previous_command, dt,
                               joint_names=robot.joint_names)
        except QPInfeasibleError as exc:
            # Moving fast toward a near limit: both assemblies refuse, naming the same joint.
            with pytest.raises(QPInfeasibleError) as fused_exc:
                ctrl.assemble(kin, dt)
            assert str(fused_exc.value) == str(exc)
            n_infeasible += 1
            continue
        fused = ctrl.assemble(kin, dt)  # in the controller's workspace, not build_qp's
        n_compared += 1
        np.testing.assert_allclose(fused.P, generic.P, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(fused.q, generic.q, rtol=1e-14, atol=1e-15)
        np.testing.assert_array_equal(fused.lb, generic.lb)
        np.testing.assert_array_equal(fused.ub, generic.ub)
        # The frame task's error against forward kinematics.
        p, R = robot.fk(q)
        np.testing.assert_allclose(ctrl.frame_task.error[:3], p_ref - p, atol=1e-15)
        np.testing.assert_allclose(ctrl.frame_task.error[3:], pin.log3(R_ref @ R.T),
                                   atol=1e-12)
    assert (n_infeasible > 0) == near_limits


def test_controller_assembly_near_a_singularity_equals_build_qp(robot):
    # The damping (and hence the cached mu I) changes from tick to tick here.
    ctrl = FusedDiffIKController(robot)
    q = np.array([0.0, 0.3, 0.0, -0.0698, 0.0, 0.4, 0.0])
    ctrl.reset(q)
    far = robot.fk(q)[0] * 1.5
    for _ in range(30):
        kin = robot.compute_kinematics(q.copy())
        ctrl.frame_task.set_target(far, ctrl.hold_rotation)
        fused = ctrl.assemble(kin, ctrl.settings.dt)
        H = fused.P.copy()
        generic = build_qp(kin, ctrl.tasks, ctrl.limits, ctrl.previous_command,
                           ctrl.settings.dt)
        np.testing.assert_allclose(H, generic.P, rtol=1e-14, atol=1e-15)
        q = ctrl.step(q, far).q_next
    assert ctrl.damping_task.value > 10 * ctrl.settings.damping


def test_edited_limit_list_is_honoured(robot):
    # Replacing a limit after construction leaves the fused assembly for build_qp.
    ctrl = FusedDiffIKController(robot)
    assert ctrl.uses_fast_path and not DiffIKController(robot).uses_fast_path
    slow = 0.01 * robot.limits.v_max
    ctrl.limits[1] = VelocityLimit(v_max=slow)
    assert not ctrl.uses_fast_path
    q = robot.q_neutral.copy()
    ctrl.reset(q)
    target = robot.fk(q)[0] + np.array([0.05, 0.0, 0.0])
    for _ in range(50):
        res = ctrl.step(q, target)
        assert np.all(np.abs(res.dq) <= slow + 1e-12)
        q = res.q_next
    assert np.max(np.abs(res.dq) - slow) > -1e-9  # the slow limit is active


def test_reset_to_a_velocity_beyond_the_limits_is_infeasible(robot):
    # |v_prev| > v_max + a_max dt: the acceleration and velocity bounds of joint 3 cross.
    ctrl = DiffIKController(robot)
    dq = np.zeros(7)
    dq[2] = robot.limits.v_max[2] + 2 * robot.limits.a_max[2] * ctrl.settings.dt
    ctrl.reset(robot.q_neutral, dq)
    with pytest.raises(QPInfeasibleError, match="panda_joint3"):
        ctrl.step(robot.q_neutral, robot.fk(robot.q_neutral)[0])


def test_fast_result_is_an_ordinary_frozen_result():
    dq, q_next = np.arange(7.0), np.ones(7)
    fast = IKResult.of(dq, q_next, 12.5, 1e-3)
    assert fast == IKResult(dq=dq, q_next=q_next, solve_time_us=12.5, position_error=1e-3)
    assert fast.status == "ok" and fast.dq is dq
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.dq = q_next


def test_rotation_check_tolerance(robot):
    ctrl = DiffIKController(robot)
    ctrl.reset(robot.q_neutral)
    p0, R0 = robot.fk(robot.q_neutral)
    # Within the 1e-6 orthonormality tolerance: accepted; beyond it, or a reflection: rejected.
    ctrl.step(robot.q_neutral, p0, None, R0 * (1 + 2e-7))
    with pytest.raises(InvalidConfigurationError, match="rotation"):
        ctrl.step(robot.q_neutral, p0, None, R0 * (1 + 1e-5))
    with pytest.raises(InvalidConfigurationError, match="rotation"):
        ctrl.step(robot.q_neutral, p0, None, R0 @ np.diag([1.0, 1.0, -1.0]))
    # Lists are accepted as the rotation like arrays.
    ctrl.step(robot.q_neutral, p0, None, R0.tolist())


def lockstep(robot, settings, n_steps, reference, dq0=None, atol=1e-9):
    """Commands of the shortcut and full-solve controllers at the same measured states.

    The state follows the shortcut controller; both get the same q and target every period.
    """
    on = FusedDiffIKController(robot, dataclasses.replace(settings, unconstrained_shortcut=True))
    off = FusedDiffIKController(robot,
                                dataclasses.replace(settings, unconstrained_shortcut=False))
    q = robot.q_neutral.copy()
    on.reset(q, dq0)
    off.reset(q, dq0)
    taken = []
    for k in range(n_steps):
        pos, vel = reference(k * settings.dt)
        before = on.n_shortcut
        a, b = on.step(q, pos, vel), off.step(q, pos, vel)
        taken.append(on.n_shortcut > before)
        np.testing.assert_allclose(a.dq, b.dq, rtol=0, atol=atol, err_msg=f"period {k}")
        assert a.status == b.status == "ok"
        q = a.q_next
    assert on.n_steps == off.n_steps == n_steps and off.n_shortcut == 0
    return on, np.array(taken)


@pytest.mark.parametrize("solver", SUPPORTED_SOLVERS)
def test_shortcut_equals_the_full_solve_along_a_fast_circle(robot, solver):
    # The abrupt start (a 0.5 Hz circle reached in 20 ms) saturates acceleration bounds for
    # ~0.2 s, then tracking leaves every bound inactive: both paths are exercised.
    p0, _ = robot.fk(robot.q_neutral)
    # The iterative solvers' commands stay ~1e-8 rad/s off the optimum on some periods (where
    # a bound was just released) even at a 1e-11 tolerance, so they are compared at 1e-7;
    # DAQP, an active-set method, at 1e-9. (tests/test_qp.py compares all three with the
    # closed form at 1e-9 on single QPs.)
    settings = IKSettings(solver=solver,
                          solver_tolerance=1e-9 if solver == "daqp" else 1e-11)
    on, taken = lockstep(robot, settings, 300,
                         lambda t: smooth_circle(p0, t, freq=0.5, ramp=0.02),
                         atol=1e-9 if solver == "daqp" else 1e-7)
    assert 0 < on.n_shortcut < on.n_steps
    assert on.n_shortcut == taken.sum()
    assert taken[-20:].all()  # steady tracking: no bound active


def test_shortcut_is_not_taken_while_a_bound_is_active(robot):
    # Reset to a fast joint 1 with the target held: stopping takes many periods, during which
    # the acceleration bound of joint 1 is active and the solver must run.
    ctrl_dq = np.zeros(7)
    ctrl_dq[0] = 1.0
    p0, _ = robot.fk(robot.q_neutral)
    on, taken = lockstep(robot, IKSettings(), 40, lambda t: (p0, np.zeros(3)), dq0=ctrl_dq)
    assert not taken.any() and on.n_shortcut == 0
    a_dt = robot.limits.a_max[0] * on.settings.dt
    # Still braking after 40 periods, never faster than the acceleration bound.
    assert 1.0 - 40 * a_dt - 1e-9 <= on.previous_command[0] < 1.0


def test_shortcut_with_cartesian_velocity_rows(robot):
    p0, _ = robot.fk(robot.q_neutral)
    on, taken = lockstep(robot, IKSettings(cartesian_velocity_limit=True), 150,
                         lambda t: smooth_circle(p0, t, freq=2.0, ramp=0.05))
    assert 0 < on.n_shortcut < on.n_steps
    on.reset(robot.q_neutral)
    assert on.n_steps == on.n_shortcut == 0


def test_shortcut_setting_must_be_a_bool():
    with pytest.raises(InvalidConfigurationError, match="unconstrained_shortcut"):
        IKSettings(unconstrained_shortcut=1)


@pytest.mark.parametrize("cartesian_rows", [False, True])
def test_fused_controller_equals_the_plain_one(robot, cartesian_rows):
    """The fast path (fused QP, solver shortcut) against the plain controller, in closed loop.

    The state follows the plain controller; both get the same q and target every period,
    through an abrupt start that saturates the acceleration bounds and into steady tracking.
    """
    settings = IKSettings(cartesian_velocity_limit=cartesian_rows)
    plain, fused = DiffIKController(robot, settings), FusedDiffIKController(robot, settings)
    assert fused.uses_fast_path and not plain.uses_fast_path
    p0, _ = robot.fk(robot.q_neutral)
    q = robot.q_neutral.copy()
    plain.reset(q)
    fused.reset(q)
    for k in range(300):
        pos, vel = smooth_circle(p0, k * settings.dt, freq=1.0, ramp=0.02)
        a, b = plain.step(q, pos, vel), fused.step(q, pos, vel)
        np.testing.assert_allclose(b.dq, a.dq, rtol=0, atol=1e-9, err_msg=f"period {k}")
        np.testing.assert_allclose(b.q_next, a.q_next, rtol=0, atol=1e-12)
        assert b.position_error == a.position_error
        q = a.q_next
    assert 0 < fused.n_shortcut < fused.n_steps == plain.n_steps == 300


@settings(max_examples=200, deadline=None, derandomize=True)
@given(quat=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
           lambda x: np.linalg.norm(x) > 0.1),
       noise=st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9),
       scale=st.floats(0.0, 1e-5), reflect=st.booleans())
def test_rotation_validation_drawn(quat, noise, scale, reflect):
    """as_rotation_matrix accepts exactly the matrices within 1e-6 of orthonormal with det > 0
    (checked independently with numpy)."""
    from scipy.spatial.transform import Rotation

    from controllers.validation import as_rotation_matrix

    R = Rotation.from_quat(quat).as_matrix() + scale * np.reshape(noise, (3, 3))
    if reflect:
        R = R @ np.diag([1.0, 1.0, -1.0])
    residual = np.abs(R @ R.T - np.eye(3)).max()
    valid = residual < 1e-6 and np.linalg.det(R) > 0
    if valid:
        np.testing.assert_array_equal(as_rotation_matrix(R, "R"), R)
    else:
        with pytest.raises(InvalidConfigurationError, match="rotation"):
            as_rotation_matrix(R, "R")


def _rotating(R0, t, rate=0.05):
    """R0 turned about the base z axis at ``rate`` rad/s, and that angular velocity."""
    return pin.exp3(np.array([0.0, 0.0, rate * t])) @ R0, np.array([0.0, 0.0, rate])


@pytest.mark.parametrize("case", ["abrupt_start", "near_a_limit", "oriented", "rows"])
def test_command_on_lists_is_step_bit_for_bit(robot, case):
    """The loop's list interface against step, both controllers at the same state every
    period: the same commands to the bit, the same shortcut count and previous command,
    through saturated acceleration bounds, a joint near its position limit (the path that
    goes through step) and an orientation target."""
    settings = IKSettings(cartesian_velocity_limit=case == "rows")
    by_step, by_command = FusedDiffIKController(robot, settings), FusedDiffIKController(robot,
                                                                                      settings)
    q = robot.q_neutral.copy()
    if case == "near_a_limit":
        q[3] = robot.limits.q_max[3] - 0.02  # joint 4 within its braking distance
    p0, R0 = robot.fk(q)
    by_step.reset(q)
    by_command.reset(q)
    for k in range(300):
        t = k * settings.dt
        pos, vel = smooth_circle(p0, t, freq=0.5, ramp=0.05)
        R, w = _rotating(R0, t) if case == "oriented" else (None, None)
        a = by_step.step(q, pos, vel, R, w)
        q_next, dq, us = by_command.command(q.tolist(), pos.tolist(), vel.tolist(), R,
                                            None if w is None else w.tolist())
        assert type(q_next) is list and type(dq) is list and us > 0
        assert q_next == a.q_next.tolist() and dq == a.dq.tolist(), f"period {k}"
        assert by_command.frame_task.position_error == a.position_error
        q = a.q_next
    assert by_command.n_steps == by_step.n_steps == 300
    assert by_command.n_shortcut == by_step.n_shortcut
    if case != "rows":
        assert 0 < by_step.n_shortcut < 300  # both paths were exercised
    np.testing.assert_array_equal(by_command.previous_command, by_step.previous_command)
    # The plain controller's command is its step on arrays.
    plain = DiffIKController(robot, settings)
    plain.reset(robot.q_neutral)
    again = DiffIKController(robot, settings)
    again.reset(robot.q_neutral)
    res = again.step(robot.q_neutral, p0, np.zeros(3))
    assert plain.command(robot.q_neutral.tolist(), p0.tolist(), [0.0] * 3)[:2] == \
        (res.q_next.tolist(), res.dq.tolist())


def test_command_refuses_bad_input_as_step_does(robot):
    ctrl = FusedDiffIKController(robot)
    q, p0 = robot.q_neutral.tolist(), robot.fk(robot.q_neutral)[0].tolist()
    with pytest.raises(InvalidConfigurationError, match="reset"):
        ctrl.command(q, p0)
    ctrl.reset(robot.q_neutral)
    with pytest.raises(InvalidConfigurationError, match="q must be finite"):
        ctrl.command([np.nan] + q[1:], p0)
    with pytest.raises(InvalidConfigurationError, match="shape"):
        ctrl.command(q[:6], p0)
    with pytest.raises(InvalidConfigurationError, match="target_velocity"):
        ctrl.command(q, p0, [0.0, np.inf, 0.0])
    with pytest.raises(InvalidConfigurationError, match="target_rotation"):
        ctrl.command(q, p0, None, np.eye(3) * 2.0)
    assert ctrl.n_steps == 0
    assert ctrl.command(q, p0)[1] == pytest.approx([0.0] * 7, abs=1e-9)
    # Bounds that cross after a reset to a velocity beyond the limits: step's error.
    dq = np.zeros(7)
    dq[2] = robot.limits.v_max[2] + 2 * robot.limits.a_max[2] * ctrl.settings.dt
    ctrl.reset(robot.q_neutral, dq)
    with pytest.raises(QPInfeasibleError, match="panda_joint3"):
        ctrl.command(q, p0)
