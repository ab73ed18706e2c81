"""The differential-IK QP: pieces, closed forms, solver agreement, infeasibility."""

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import (
    SUPPORTED_SOLVERS,
    AccelerationLimit,
    CartesianVelocityLimit,
    ConfigurationLimit,
    DampingTask,
    FrameTask,
    PostureTask,
    QPInfeasibleError,
    QPWorkspace,
    UnknownSolverError,
    VelocityLimit,
    braking_velocity,
    build_qp,
    solve_ik,
    solve_problem,
    unconstrained_solution,
)

DT = 1e-3


def braking_travel(v, a, dt):
    """Brute force: distance covered holding v for dt, then slowing by a dt per period."""
    travel = 0.0
    while v > 0:
        travel += v * dt
        v -= a * dt
    return travel


def test_braking_velocity_is_the_largest_stoppable_command():
    rng = np.random.default_rng(0)
    a = rng.uniform(5, 20, size=200)
    d = rng.uniform(0, 0.05, size=200)
    v = braking_velocity(d, a, DT)
    for vi, ai, di in zip(v, a, d, strict=True):
        assert braking_travel(vi, ai, DT) <= di + 1e-12
        assert braking_travel(vi + 1e-6, ai, DT) > di
    # Continuous limit sqrt(2 a d) for distances much larger than a dt^2.
    np.testing.assert_allclose(braking_velocity(np.array([1.0]), np.array([10.0]), 1e-6),
                               np.sqrt(2 * 10.0), rtol=1e-5)
    assert braking_velocity(np.array([-0.1]), np.array([10.0]), DT)[0] == 0.0


def test_braking_bound_stays_reachable_under_acceleration_limit():
    # From a command at the bound, the next period's bound is within a_max dt (no dead end).
    rng = np.random.default_rng(1)
    a = rng.uniform(5, 20, size=500)
    d = rng.uniform(0, 0.5, size=500)
    v = braking_velocity(d, a, DT)
    v_next = braking_velocity(d - v * DT, a, DT)
    assert np.all(v_next >= v - a * DT - 1e-12)


def limit_bounds(limit, q, dq_prev, dt=DT):
    lb, ub = np.full(q.size, -np.inf), np.full(q.size, np.inf)
    limit.bounds(q, dq_prev, dt, lb, ub)
    return lb, ub


def test_configuration_limit_near_far_and_beyond(robot):
    lim = robot.limits
    v_cap = lim.v_max
    cfg = ConfigurationLimit(q_min=lim.q_min, q_max=lim.q_max, a_max=lim.a_max, v_cap=v_cap)
    zero = np.zeros(7)
    # Far from every limit the bound exceeds v_cap: nothing is written.
    lb, ub = limit_bounds(cfg, robot.q_neutral, zero)
    assert np.all(np.isinf(lb)) and np.all(np.isinf(ub))
    # 1 mrad below the upper limit of joint 1: the braking bound, not v_cap.
    q = robot.q_neutral.copy()
    q[0] = lim.q_max[0] - 1e-3
    lb, ub = limit_bounds(cfg, q, zero)
    expected = braking_velocity(np.array([1e-3]), lim.a_max[:1], DT)[0]
    assert ub[0] == pytest.approx(expected) and expected < v_cap[0]
    assert lb[0] == -v_cap[0]
    # Beyond the limit the joint must move back by at least the excess within one period.
    q[0] = lim.q_max[0] + 1e-4
    lb, ub = limit_bounds(cfg, q, zero)
    assert ub[0] == pytest.approx(-1e-4 / DT)
    # Uncapped, the braking bound is always evaluated; the capped one agrees wherever it is
    # below the cap, on either side of the activity threshold.
    uncapped = ConfigurationLimit(q_min=lim.q_min, q_max=lim.q_max, a_max=lim.a_max)
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = rng.uniform(lim.q_min, lim.q_max)
        j = rng.integers(7)
        q[j] = lim.q_max[j] - rng.uniform(0, 0.5)  # near a limit, sometimes within reach
        lb_u, ub_u = limit_bounds(uncapped, q, zero)
        assert np.all(np.isfinite(lb_u)) and np.all(np.isfinite(ub_u))
        lb_c, ub_c = limit_bounds(cfg, q, zero)
        np.testing.assert_allclose(np.minimum(ub_c, v_cap), np.minimum(ub_u, v_cap))
        np.testing.assert_allclose(np.maximum(lb_c, -v_cap), np.maximum(lb_u, -v_cap))


def test_velocity_and_acceleration_limits(robot):
    v_max, a_max = robot.limits.v_max, robot.limits.a_max
    dq_prev = np.linspace(-1, 1, 7)
    lb, ub = limit_bounds(VelocityLimit(v_max=v_max), robot.q_neutral, dq_prev)
    np.testing.assert_array_equal(ub, v_max)
    np.testing.assert_array_equal(lb, -v_max)
    lb, ub = limit_bounds(AccelerationLimit(a_max=a_max), robot.q_neutral, dq_prev)
    np.testing.assert_allclose(ub, dq_prev + a_max * DT)
    np.testing.assert_allclose(lb, dq_prev - a_max * DT)


@pytest.mark.parametrize("noise", [0.0, 1e-6])
def test_braking_stops_a_fast_joint_at_its_limit(robot, noise):
    # Joint-space pull far beyond the upper limits with the Franka limits as constraints,
    # integrated exactly (noise = 0) or measured with errors of up to 1 urad. With a braking
    # deceleration of 0.9 a_max every period stays feasible and no limit is crossed.
    lim = robot.limits
    rng = np.random.default_rng(6)
    limits = [ConfigurationLimit(q_min=lim.q_min, q_max=lim.q_max, a_max=0.9 * lim.a_max,
                                 v_cap=lim.v_max),
              VelocityLimit(v_max=lim.v_max), AccelerationLimit(a_max=lim.a_max)]
    q = robot.q_neutral.copy()
    tasks = [PostureTask(target=lim.q_max + 1.0, weight=1.0, gain=50.0),
             DampingTask(damping=1e-6, singular_damping=0.0)]
    dq_prev = np.zeros(7)
    peak = np.zeros(7)
    for _ in range(2000):
        q_meas = np.minimum(q + rng.uniform(-noise, noise, size=7), lim.q_max)
        kin = robot.compute_kinematics(q_meas)
        dq = solve_ik(kin, tasks, limits, dq_prev, DT).copy()
        assert np.all(np.abs(dq - dq_prev) <= lim.a_max * DT + 1e-9)
        assert np.all(np.abs(dq) <= lim.v_max + 1e-12)
        q = q_meas + dq * DT
        assert np.all(q <= lim.q_max + 1e-12)
        peak = np.maximum(peak, dq)
        dq_prev = dq
    np.testing.assert_allclose(q, lim.q_max, atol=1e-4 + 2 * noise)
    assert np.all(peak > 0.5)  # joints arrived fast: braking, not creeping, kept them inside


def random_state(robot, rng, spread=0.6):
    q = np.clip(robot.q_neutral + rng.normal(scale=spread, size=7), robot.limits.q_min,
                robot.limits.q_max)
    kin = robot.compute_kinematics(q)
    target_p = kin.position + rng.normal(scale=0.02, size=3)
    target_R = pin.exp3(rng.normal(scale=0.05, size=3)) @ kin.rotation
    v_ref, w_ref = rng.normal(scale=0.3, size=(2, 3))
    dq_prev = rng.normal(scale=0.5, size=7)
    return kin, target_p, target_R, v_ref, w_ref, dq_prev


def make_tasks(kin, target_p, target_R, v_ref, w_ref, posture=1e-3, damping=1e-4,
               orientation_weight=0.5):
    frame = FrameTask(position_weight=1.0, orientation_weight=orientation_weight,
                      position_gain=50.0, orientation_gain=20.0)
    frame.set_target(target_p, target_R, v_ref, w_ref)
    post = PostureTask(target=kin.q + 0.1, weight=posture, gain=2.0)
    damp = DampingTask(damping=damping, singular_damping=0.0)
    return [frame, post, damp]


def stacked_least_squares(kin, target_p, target_R, v_ref, w_ref, posture=1e-3, damping=1e-4,
                          orientation_weight=0.5):
    """The same objective written independently as min ||A v - b||^2."""
    e_p = target_p - kin.position
    e_R = pin.log3(target_R @ kin.rotation.T)
    xi = np.concatenate([v_ref + 50.0 * e_p, w_ref + 20.0 * e_R])
    sw = np.sqrt(np.repeat([1.0, orientation_weight], 3))
    xi_post = 2.0 * (kin.q + 0.1 - kin.q)
    A = np.vstack([sw[:, None] * kin.jacobian, np.sqrt(posture) * np.eye(7),
                   np.sqrt(damping) * np.eye(7)])
    b = np.concatenate([sw * xi, np.sqrt(posture) * xi_post, np.zeros(7)])
    return A, b


@pytest.mark.parametrize("solver", SUPPORTED_SOLVERS)
def test_unconstrained_equals_damped_least_squares(robot, solver):
    rng = np.random.default_rng(2)
    wide = [VelocityLimit(v_max=np.full(7, 1e3))]
    for _ in range(5):
        kin, tp, tR, v_ref, w_ref, dq_prev = random_state(robot, rng)
        lam = 1e-3
        tasks = make_tasks(kin, tp, tR, v_ref, w_ref, posture=0.0, damping=lam,
                           orientation_weight=1.0)
        v = solve_ik(kin, tasks, wide, dq_prev, DT, solver=solver)
        # Closed form of damped least squares, task-space form J^T (J J^T + lam I)^-1 xi.
        xi = np.concatenate([v_ref + 50.0 * (tp - kin.position),
                             w_ref + 20.0 * pin.log3(tR @ kin.rotation.T)])
        J = kin.jacobian
        v_dls = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), xi)
        np.testing.assert_allclose(v, v_dls, atol=1e-6)
        # With the posture task: the stacked least-squares problem (scipy lstsq).
        tasks = make_tasks(kin, tp, tR, v_ref, w_ref)
        v = solve_ik(kin, tasks, wide, dq_prev, DT, solver=solver)
        A, b = stacked_least_squares(kin, tp, tR, v_ref, w_ref)
        np.testing.assert_allclose(v, scipy.linalg.lstsq(A, b)[0], atol=1e-6)


def franka_limits(robot, acc_scale=1.0):
    lim = robot.limits
    a = acc_scale * lim.a_max
    return [ConfigurationLimit(q_min=lim.q_min, q_max=lim.q_max, a_max=a, v_cap=lim.v_max),
            VelocityLimit(v_max=lim.v_max), AccelerationLimit(a_max=a)]


def test_constrained_solution_agrees_across_solvers_and_with_bvls(robot):
    rng = np.random.default_rng(3)
    n_active = 0
    for _ in range(12):
        kin, tp, tR, v_ref, w_ref, dq_prev = random_state(robot, rng)
        v_ref *= 10  # fast references so that acceleration bounds bind
        tasks = make_tasks(kin, tp, tR, v_ref, w_ref)
        limits = franka_limits(robot, acc_scale=0.3)
        problem = build_qp(kin, tasks, limits, dq_prev, DT)
        lb, ub = problem.lb.copy(), problem.ub.copy()
        solutions = {s: solve_problem(problem, s).copy() for s in SUPPORTED_SOLVERS}
        # Independent solver: bounded-variable least squares on the stacked objective.
        A, b = stacked_least_squares(kin, tp, tR, v_ref, w_ref)
        ref = scipy.optimize.lsq_linear(A, b, bounds=(lb, ub), method="bvls", tol=1e-14).x
        for v in solutions.values():
            assert np.all(v >= lb - 1e-9) and np.all(v <= ub + 1e-9)
            np.testing.assert_allclose(v, ref, atol=1e-6)
        n_active += int(np.sum(np.isclose(ref, lb) | np.isclose(ref, ub)))
    assert n_active > 0  # the states exercised the bounds


def test_cartesian_velocity_rows_agree_across_solvers(robot):
    rng = np.random.default_rng(4)
    lim = robot.limits
    rows = [CartesianVelocityLimit(v_max=lim.cartesian_v_max)]
    ws = QPWorkspace(7, 6)
    for _ in range(5):
        kin, tp, tR, v_ref, w_ref, _ = random_state(robot, rng)
        v_ref = 3.0 * v_ref / np.linalg.norm(v_ref)  # beyond 1.7 m/s: the rows bind
        tasks = make_tasks(kin, tp, tR, v_ref, w_ref)
        problem = build_qp(kin, tasks, [VelocityLimit(v_max=np.full(7, 1e3))], np.zeros(7), DT,
                           row_limits=rows, workspace=ws)
        sols = [solve_problem(problem, s).copy() for s in SUPPORTED_SOLVERS]
        for v in sols:
            assert np.all(problem.G @ v <= problem.h + 1e-7)
            assert np.linalg.norm(kin.jacobian[:3] @ v) <= lim.cartesian_v_max + 1e-6
            np.testing.assert_allclose(v, sols[0], atol=1e-6)
        assert np.max(problem.G @ sols[0] - problem.h) > -1e-6  # some row is active


@pytest.mark.parametrize("solver", SUPPORTED_SOLVERS)
def test_warm_start_does_not_change_the_solution(robot, solver):
    rng = np.random.default_rng(5)
    kin, tp, tR, v_ref, w_ref, dq_prev = random_state(robot, rng)
    problem = build_qp(kin, make_tasks(kin, tp, tR, v_ref, w_ref), franka_limits(robot),
                       dq_prev, DT)
    cold = solve_problem(problem, solver).copy()
    warm = solve_problem(problem, solver, initvals=cold + 0.01)
    np.testing.assert_allclose(warm, cold, atol=1e-6)


def test_empty_bound_intersection_names_the_joint(robot):
    lim = robot.limits
    q = robot.q_neutral.copy()
    q[3] = lim.q_max[3] - 1e-4  # joint 4 almost at its upper limit...
    dq_prev = np.zeros(7)
    dq_prev[3] = 2.0  # ...and moving toward it at 2 rad/s: it cannot stop in time
    kin = robot.compute_kinematics(q)
    tasks = make_tasks(kin, kin.position, kin.rotation, np.zeros(3), np.zeros(3))
    with pytest.raises(QPInfeasibleError, match="panda_joint4"):
        build_qp(kin, tasks, franka_limits(robot), dq_prev, DT, joint_names=robot.joint_names)


@pytest.mark.parametrize("solver", SUPPORTED_SOLVERS)
def test_infeasible_rows_raise(robot, solver):
    # The acceleration bounds force joint 1 to keep turning fast while the TCP speed rows
    # forbid it: consistent boxes, inconsistent rows, so only the solver can tell.
    lim = robot.limits
    kin = robot.compute_kinematics(robot.q_neutral.copy())
    dq_prev = np.zeros(7)
    dq_prev[0] = 2.0
    tasks = make_tasks(kin, kin.position, kin.rotation, np.zeros(3), np.zeros(3))
    problem = build_qp(kin, tasks, [VelocityLimit(v_max=lim.v_max),
                                    AccelerationLimit(a_max=lim.a_max)],
                       dq_prev, DT, row_limits=[CartesianVelocityLimit(v_max=0.05)])
    with pytest.raises(QPInfeasibleError):
        solve_problem(problem, solver)


def test_unknown_solver(robot):
    kin = robot.compute_kinematics(robot.q_neutral.copy())
    tasks = make_tasks(kin, kin.position, kin.rotation, np.zeros(3), np.zeros(3))
    with pytest.raises(UnknownSolverError, match="quadprog|supported"):
        solve_ik(kin, tasks, [], np.zeros(7), DT, solver="quadprog")


def test_damping_grows_near_singularity(robot):
    damp = DampingTask(damping=1e-6, singular_damping=1e-2, manipulability_threshold=0.01)
    lam_ready = damp.lambda_at(robot.jacobian(robot.q_neutral))
    w_ready = damp.manipulability
    # Elbow straight and wrist aligned: a singular configuration.
    q_sing = np.array([0.0, 0.0, 0.0, -0.0698, 0.0, 0.0, 0.0])
    J = robot.jacobian(q_sing)
    lam_sing = damp.lambda_at(J)
    # Manipulability against an independent computation (singular values).
    np.testing.assert_allclose(damp.manipulability,
                               np.prod(np.linalg.svd(J, compute_uv=False)), atol=1e-9)
    np.testing.assert_allclose(w_ready, np.prod(np.linalg.svd(robot.jacobian(robot.q_neutral),
                                                              compute_uv=False)))
    assert lam_ready == pytest.approx(1e-6)
    assert lam_sing > 1e-3
    assert lam_sing == pytest.approx(1e-6 + 1e-2 * (1 - damp.manipulability / 0.01) ** 2)


def test_unknown_solver_with_precomputed_options(robot):
    # The per-solver dispatch of solve_problem still names an unsupported solver.
    kin = robot.compute_kinematics(robot.q_neutral.copy())
    tasks = make_tasks(kin, kin.position, kin.rotation, np.zeros(3), np.zeros(3))
    problem = build_qp(kin, tasks, franka_limits(robot), np.zeros(7), DT)
    with pytest.raises(UnknownSolverError, match="quadprog"):
        solve_problem(problem, "quadprog", options={})


# Solver tolerance for the 1e-9 comparisons: at the default 1e-9, OSQP stops (unpolished, no
# active set to polish) ~2e-9 rad/s from the optimum; its eps then becomes 1e-10.
TIGHT = 1e-11


def strictly_inside(v, problem):
    inside = np.all(v > problem.lb) and np.all(v < problem.ub)
    if problem.G is not None:
        inside = inside and np.all(problem.G @ v < problem.h)
    return bool(inside)


def tracking_state(robot, rng, speed):
    """A random configuration with a target near the TCP, moving at ``speed`` (m/s)."""
    q = rng.uniform(robot.limits.q_min + 0.2, robot.limits.q_max - 0.2)
    kin = robot.compute_kinematics(q)
    target_p = kin.position + rng.normal(scale=1e-3, size=3)
    target_R = pin.exp3(rng.normal(scale=1e-3, size=3)) @ kin.rotation
    v_ref = rng.normal(size=3)
    v_ref *= speed / np.linalg.norm(v_ref)
    return kin, target_p, target_R, v_ref, rng.normal(scale=0.05, size=3)


def test_unconstrained_solution_is_the_optimum_when_no_bound_is_active(robot):
    # The previous command is put within a_max dt / 2 of the independent optimum (scipy lstsq
    # on the stacked objective), so that no acceleration bound binds at it.
    rng = np.random.default_rng(11)
    lim = robot.limits
    n_compared = 0
    for _ in range(12):
        kin, tp, tR, v_ref, w_ref = tracking_state(robot, rng, 0.2)
        A, b = stacked_least_squares(kin, tp, tR, v_ref, w_ref)
        ref = scipy.linalg.lstsq(A, b)[0]
        if np.any(np.abs(ref) > 0.9 * lim.v_max):  # near a singularity: too fast
            continue
        dq_prev = ref + 0.5 * rng.uniform(-1, 1, size=7) * lim.a_max * DT
        problem = build_qp(kin, make_tasks(kin, tp, tR, v_ref, w_ref), franka_limits(robot),
                           dq_prev, DT)
        if not strictly_inside(ref, problem):  # e.g. a joint braking at its position limit
            assert unconstrained_solution(problem) is None
            continue
        n_compared += 1
        x = unconstrained_solution(problem)
        assert x is not None
        np.testing.assert_allclose(x, ref, rtol=0, atol=1e-9)
        for solver in SUPPORTED_SOLVERS:
            np.testing.assert_allclose(x, solve_problem(problem, solver, tolerance=TIGHT),
                                       rtol=0, atol=1e-9, err_msg=solver)
    assert n_compared >= 8


def test_unconstrained_solution_is_refused_when_a_bound_is_active(robot):
    # Fast references and low acceleration bounds: the unconstrained minimizer leaves the box,
    # and the solvers' optimum (checked against BVLS) has active bounds.
    rng = np.random.default_rng(3)
    n_refused = 0
    for _ in range(8):
        kin, tp, tR, v_ref, w_ref, dq_prev = random_state(robot, rng)
        tasks = make_tasks(kin, tp, tR, 10 * v_ref, w_ref)
        problem = build_qp(kin, tasks, franka_limits(robot, acc_scale=0.3), dq_prev, DT)
        A, b = stacked_least_squares(kin, tp, tR, 10 * v_ref, w_ref)
        free = scipy.linalg.lstsq(A, b)[0]
        assert not strictly_inside(free, problem)
        assert unconstrained_solution(problem) is None
        ref = scipy.optimize.lsq_linear(A, b, bounds=(problem.lb, problem.ub), method="bvls",
                                        tol=1e-14).x
        assert np.any(np.isclose(ref, problem.lb) | np.isclose(ref, problem.ub))
        n_refused += 1
    assert n_refused == 8


def test_unconstrained_solution_checks_the_rows(robot):
    rng = np.random.default_rng(4)
    rows = [CartesianVelocityLimit(v_max=robot.limits.cartesian_v_max)]
    wide = [VelocityLimit(v_max=np.full(7, 1e3))]
    ws = QPWorkspace(7, 6)
    for speed, active in ((0.3, False), (3.0, True)):
        kin, tp, tR, v_ref, w_ref = tracking_state(robot, rng, speed)
        problem = build_qp(kin, make_tasks(kin, tp, tR, v_ref, w_ref), wide, np.zeros(7), DT,
                           row_limits=rows, workspace=ws)
        A, b = stacked_least_squares(kin, tp, tR, v_ref, w_ref)
        free = scipy.linalg.lstsq(A, b)[0]
        # Within the wide box either way: only the rows decide.
        assert np.all(np.abs(free) < 1e3)
        assert strictly_inside(free, problem) != active
        x = unconstrained_solution(problem)
        if active:
            assert x is None
            continue
        np.testing.assert_allclose(x, free, rtol=0, atol=1e-9)
        for solver in SUPPORTED_SOLVERS:
            # With the rows, OSQP's iterate stays ~2e-9 rad/s off even at eps 1e-10 (its
            # stopping test is on scaled residuals); the active-set and interior-point
            # solvers reach the optimum.
            atol = 1e-8 if solver == "osqp" else 1e-9
            np.testing.assert_allclose(x, solve_problem(problem, solver, tolerance=TIGHT),
                                       rtol=0, atol=atol, err_msg=solver)


def test_unconstrained_solution_needs_a_positive_definite_hessian():
    P = np.diag([1.0, 2.0, -1.0])
    problem = __import__("qpsolvers").Problem(P, np.ones(3), lb=-np.full(3, 10.0),
                                              ub=np.full(3, 10.0))
    assert unconstrained_solution(problem) is None
    problem.P = np.diag([1.0, 2.0, 4.0])
    np.testing.assert_allclose(unconstrained_solution(problem), -np.ones(3) / [1, 2, 4])


@settings(max_examples=200, deadline=None, derandomize=True)
@given(distance=st.floats(0.0, 0.5), a=st.floats(1.0, 30.0),
       dt=st.sampled_from([5e-4, 1e-3, 2e-3]))
def test_braking_recurrence_drawn(distance, a, dt):
    """braking_velocity inverts the braking travel T(v) = v dt + T(v - a dt) (brute force),
    and is the largest command that can still stop within the distance."""
    v = float(braking_velocity(np.array([distance]), np.array([a]), dt)[0])
    assert v >= 0.0
    assert braking_travel(v, a, dt) <= distance + 1e-12
    assert braking_travel(v + 1e-6, a, dt) > distance
    if v > a * dt:
        assert braking_travel(v, a, dt) == pytest.approx(
            v * dt + braking_travel(v - a * dt, a, dt), abs=1e-15)
