"""The friction's change reserved in the braking jerk box under noise: the law's slope bound
against finite differences, the reserve against a brute-force sampling of the friction's
change, its feasibility, and the noise-free path left alone; the same reserve on tracking ticks
(its plain-float bounds against the NumPy ones and a brute force, its cheap tests against the
exact cut, and noisy table-touch runs within the jerk limit)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from executor.brake import BRAKE_FRACTION
from executor.braking_box import PREDICT_STEPS
from executor.deficit_sensing import DeficitSensing
from executor.disturbance import AccelerationObserver
from executor.execution import execute
from executor.friction_reserve import (
    INVERSE_INERTIA_BOUND,
    FrictionReserve,
    TrackingReserve,
    friction_reserve_for,
    inverse_inertia_bound,
    law_slope_bound,
)
from executor.joint_control import BRAKE_HEADROOM, COMMAND_MARGIN, JointTorqueControl
from executor.noise_margin import MARGIN_SIGMAS, noise_margins, velocity_noise_std
from executor.plan import load_plan
from executor.plant_friction import GazFriction
from executor.plants import controller_model
from executor.sensing import DEFICIT_STEP_STD, DeficitKalmanFilter
from executor.settings import ExecutorSettings
from tests.executor_helpers import TABLE_TOUCH

DT = 1e-3


def _inverse_inertia(robot, q):
    m = pin.computeMinverse(robot.model, robot.model.createData(), q)
    return np.triu(m) + np.triu(m, 1).T


def _friction_changes(robot, law, rng, a_box, band, margin, n_states=60, n_samples=400):
    """Random states ``(M^-1, v_hat, u, change)``: a configuration within the limits, an
    estimate near rest, a previous command within ``a_box``, and the friction's change between
    two steps with the law itself, ``(tau_f(v + a dt) - tau_f(v)) M^-T`` (rows: samples), for
    accelerations within ``margin`` of ``u`` and both velocities within ``band`` (plus the
    predicted steps' reach) of the estimate: the brute force the reserves' bounds must hold."""
    lim = robot.limits
    reach = PREDICT_STEPS * DT * a_box
    for _ in range(n_states):
        q = lim.q_min + rng.random(7) * (lim.q_max - lim.q_min)
        minv = _inverse_inertia(robot, q)
        v_hat = rng.uniform(-0.15, 0.15, 7)
        u = rng.uniform(-1.0, 1.0, 7) * a_box
        a = u + rng.uniform(-margin, margin, (n_samples, 7))
        v = v_hat + rng.uniform(-1.0, 1.0, (n_samples, 7)) * (band + reach - np.abs(a) * DT)
        yield minv, v_hat, u, (law.torque(v + a * DT) - law.torque(v)) @ minv.T


def test_the_slope_bound_is_the_largest_finite_difference_slope():
    """Over random velocity intervals (some across ``-phi``, some at speed) the bound equals
    the largest central-difference slope of the law on a fine grid of the interval."""
    law, rng = GazFriction(), np.random.default_rng(0)
    for _ in range(200):
        centre = rng.uniform(-1.5, 1.5, 7) * rng.choice([0.05, 1.0], 7)
        half = rng.uniform(0.0, 0.2, 7)
        low, high = centre - half, centre + half
        bound = np.array(law_slope_bound(law, low.tolist(), high.tolist()))
        grid = np.linspace(low, high, 4001)                    # rows: points, columns: joints
        h = 1e-6
        slope = (law.torque(grid + h) - law.torque(grid - h)) / (2 * h)
        np.testing.assert_allclose(bound, slope.max(axis=0), rtol=1e-4, atol=1e-9)
    # The peak is A alpha / 4 (N m s/rad) at -phi.
    peak = law_slope_bound(law, (-law.phi).tolist(), (-law.phi).tolist())
    np.testing.assert_allclose(peak, law.a * law.alpha / 4.0, rtol=1e-12)


def test_the_reserve_bounds_the_friction_change_by_brute_force(robot):
    """Per random configuration, estimate and previous command: the friction's change between
    two steps, ``M^-1 (tau_f(v + a dt) - tau_f(v))`` with the law itself, for true velocities
    anywhere in the band the reserve assumes and accelerations within the margin of the
    previous command, lies within ``[-R+, R-]``; where a joint sits at the law's peak and
    only it accelerates, the change reaches the bound (within the step's curvature)."""
    lim, law, rng = robot.limits, GazFriction(), np.random.default_rng(1)
    std, margin = 0.0157, 0.4
    reserve = FrictionReserve(law, std, MARGIN_SIGMAS, DT)
    a_box = (BRAKE_FRACTION + BRAKE_HEADROOM) * lim.a_max
    for minv, v_hat, u, change in _friction_changes(robot, law, rng, a_box,
                                                    MARGIN_SIGMAS * std, margin):
        r_minus, r_plus = (np.array(r) for r in reserve.bounds(minv, v_hat, u, margin, a_box))
        assert np.all(change <= r_minus + 1e-12) and np.all(change >= -r_plus - 1e-12)
    q = 0.5 * (lim.q_min + lim.q_max)
    minv = _inverse_inertia(robot, q)
    for j in range(7):
        u = np.zeros(7)
        u[j] = a_box[j]
        r_minus, _ = reserve.bounds(minv, (-law.phi).tolist(), u, 0.0, a_box)
        v = -law.phi - 0.5 * u * DT                            # the step straddles the peak
        change = minv @ (law.torque(v + u * DT) - law.torque(v))
        assert change[j] == pytest.approx(r_minus[j], rel=5e-3)


def test_the_reserve_never_closes_the_jerk_box_and_vanishes_at_speed(robot):
    """Feasibility: over random configurations with every joint at the law's peak slope and
    accelerating at the braking box's bound (the worst case), each side of the reserve stays
    below the kept jerk box less the noise margin, so the sent acceleration may always hold
    (``c_k = c_{k-1}``) and the box on ``u`` never closes; at 1 rad/s and beyond the reserve
    is below 2 % of the box, so the stop's ramps at speed keep the plain box."""
    lim, law, rng = robot.limits, GazFriction(), np.random.default_rng(2)
    sigma = 3e-3
    gain = DeficitKalmanFilter(sigma, 2.0, DT, rng, deficit_step_std=DEFICIT_STEP_STD).gain
    reserve = FrictionReserve(law, velocity_noise_std(sigma, gain, DT), MARGIN_SIGMAS, DT)
    jerk_margin = 30.0   # rad/s^3: above the 3 mrad noise margin (29.2, tests/test_noise_margin)
    jdt = ((1.0 - COMMAND_MARGIN) * lim.j_max - jerk_margin) * DT
    a_box = (BRAKE_FRACTION + BRAKE_HEADROOM) * lim.a_max
    worst = np.zeros(7)
    for _ in range(500):
        q = lim.q_min + rng.random(7) * (lim.q_max - lim.q_min)
        minv = _inverse_inertia(robot, q)
        u = a_box * rng.choice([-1.0, 1.0], 7)
        for bounds in (reserve.bounds(minv, (-law.phi).tolist(), u, 0.4, a_box),):
            worst = np.maximum(worst, np.maximum(*(np.array(b) for b in bounds)) / jdt)
        fast = reserve.bounds(minv, (np.sign(rng.random(7) - 0.5) * 1.0).tolist(), u, 0.4,
                              a_box)
        assert max(max(fast[0]), max(fast[1])) < 0.02 * jdt.min()
    assert np.all(worst < 1.0), worst


def _noisy_control(robot, noise):
    """The joint control as the loop builds it on the panda plant, with the deficit sensing
    attached under noise."""
    obs = AccelerationObserver(DT, [8.7, 8.7, 8.7, 8.7, 1.2, 1.2, 1.2], delay_periods=1)
    margins = (0.4, 29.0) if noise else (0.0, 0.0)
    control = JointTorqueControl(robot, 400.0, 40.0, DT, None, 1000.0, obs, *margins)
    if noise:
        est = DeficitKalmanFilter(noise, 2.0, DT, np.random.default_rng(0),
                                  deficit_step_std=DEFICIT_STEP_STD)
        DeficitSensing(est, obs, robot.model, robot.data)
    return control


def test_only_noisy_braking_reserves_the_friction(robot):
    """Noise-free (the predicted box's path) and without an observer (the ideal plant) the
    braking never builds a reserve, so those commands are the ones before it bit for bit;
    under noise it is built from the deficit filter (its velocity std, the law unscaled)."""
    quiet = _noisy_control(robot, 0.0)
    quiet.braking(BRAKE_FRACTION)
    assert quiet.friction_reserve is None
    plain = JointTorqueControl(robot, 400.0, 40.0, DT)
    plain.braking(1.0)
    assert plain.friction_reserve is None and plain._sent_box is None
    noisy = _noisy_control(robot, 3e-3)
    noisy.braking(1.0)      # at the full limits too
    reserve = noisy.friction_reserve
    assert reserve is not None and noisy._sent_box is not None
    gain = noisy.observer.source.estimator.gain
    assert reserve.band == pytest.approx(MARGIN_SIGMAS * velocity_noise_std(3e-3, gain, DT))
    assert friction_reserve_for(None, DT) is None


def test_the_deficit_bound_holds_by_brute_force(robot):
    """Per random configuration and estimate: the friction's deficit at any true velocity in
    the band the bound assumes, ``M^-1 tau_f(v)`` with the law itself, lies within ``B`` of
    the one at the estimate; a joint alone at the law's peak reaches it (to the curvature over
    the band)."""
    lim, law, rng = robot.limits, GazFriction(), np.random.default_rng(3)
    std = 0.0157
    reserve = FrictionReserve(law, std, MARGIN_SIGMAS, DT)
    a_box = (BRAKE_FRACTION + BRAKE_HEADROOM) * lim.a_max
    spread = MARGIN_SIGMAS * std + PREDICT_STEPS * DT * a_box
    for _ in range(60):
        q = lim.q_min + rng.random(7) * (lim.q_max - lim.q_min)
        minv = _inverse_inertia(robot, q)
        v_hat = rng.uniform(-0.15, 0.15, 7)
        bound = np.array(reserve.deficit_bound(minv, v_hat, a_box))
        v = v_hat + rng.uniform(-1.0, 1.0, (400, 7)) * spread
        change = (law.torque(v) - law.torque(v_hat)) @ minv.T
        assert np.all(np.abs(change) <= bound + 1e-12)
    minv = _inverse_inertia(robot, 0.5 * (lim.q_min + lim.q_max))
    for i in range(7):
        v_hat = np.full(7, 2.0)                       # at speed: the law is flat there
        v_hat[i] = -law.phi[i]
        bound = np.array(reserve.deficit_bound(minv, v_hat, a_box))
        v = v_hat.copy()
        v[i] += spread[i]
        change = minv @ (law.torque(v) - law.torque(v_hat))
        assert np.abs(change[i]) <= bound[i]
        assert np.abs(change[i]) >= 0.6 * bound[i], np.abs(change[i]) / bound[i]


def test_the_full_limits_under_noise_keep_the_deficit_reserve(robot):
    """Braking at the full limits under noise, a command far beyond the box is cut so that the
    predicted acceleration ``u + z_next - w^`` lies within the box less the deficit bound,
    never below the braking fraction of the limits."""
    lim = robot.limits
    control = _noisy_control(robot, 3e-3)
    control.braking(1.0)
    q = (0.5 * (lim.q_min + lim.q_max)).tolist()
    dq = (-control.friction_reserve.friction.phi).tolist()
    bound = control.friction_reserve.deficit_bound(_inverse_inertia(robot, np.array(q)), dq,
                                                   control._sent_box)
    top = np.maximum(np.array(control._sent_box) - bound, BRAKE_FRACTION * lim.a_max)
    for sign in (1.0, -1.0):
        lo, hi = [-np.inf] * 7, [np.inf] * 7
        u = (sign * 10.0 * lim.a_max).tolist()
        assert control._within_deficit_reserve(u, q, dq, lo, hi)
        obs = control.observer
        w = np.array(obs.source.deficit)
        z_next = np.array(obs.z) + obs.smoothing * (w - np.array(obs.z))
        p = np.array(u) + z_next - w
        np.testing.assert_allclose(np.abs(p), top, rtol=1e-12)
    assert np.any(top > BRAKE_FRACTION * lim.a_max) and np.any(bound)


# -- the reserve on tracking ticks ---------------------------------------------------------------


def _tracking(robot, sigma=3e-3, margin=1.2):
    """The tracking reserve at ``sigma`` of encoder noise over the tracking box of the kept
    limits (what the joint control builds)."""
    gain = DeficitKalmanFilter(sigma, 2.0, DT, np.random.default_rng(0),
                               deficit_step_std=DEFICIT_STEP_STD).gain
    reserve = FrictionReserve(GazFriction(), velocity_noise_std(sigma, gain, DT), MARGIN_SIGMAS,
                              DT)
    a_box = (1.0 - COMMAND_MARGIN) * robot.limits.a_max - margin
    return TrackingReserve(reserve, a_box.tolist(), margin), reserve, a_box


def _upper(minv):
    """``M^-1`` as pinocchio leaves it, only the upper triangle meaningful (the lower one set
    to garbage, so that a read of it fails the comparisons)."""
    out = np.triu(minv) + np.tril(np.full_like(minv, 1e6), -1)
    return out.tolist()


def test_the_inverse_inertia_bound_holds_over_the_joint_space(robot):
    """``K_ji`` bounds ``|(M^-1)_ji|`` over configurations drawn afresh (uniform within the
    limits, and the limits' corners on the three most coupled wrist and elbow joints), with
    room: at most 0.75 of it anywhere, so the bound is not at the edge of what was sampled."""
    lim, rng = robot.limits, np.random.default_rng(11)
    bound = np.array(INVERSE_INERTIA_BOUND)
    np.testing.assert_array_equal(bound, bound.T)
    worst = np.zeros((7, 7))
    qs = [lim.q_min + rng.random(7) * (lim.q_max - lim.q_min) for _ in range(3000)]
    for corner in range(8):
        q = 0.5 * (lim.q_min + lim.q_max)
        for k, j in enumerate((3, 4, 5)):
            q[j] = lim.q_max[j] if corner >> k & 1 else lim.q_min[j]
        qs.append(q)
    for q in qs:
        worst = np.maximum(worst, np.abs(_inverse_inertia(robot, q)))
    assert np.all(worst <= 0.75 * bound), worst / bound


@pytest.mark.parametrize("mass_kg", [0.5, 3.0])
def test_the_bound_of_a_known_payload_model_holds_over_the_joint_space(robot, mass_kg):
    """The controller's model with a known payload (heavier, so its ``M^-1`` is below the
    arm's) gets the rows ``sqrt(K_jj K_ii)``; they bound its ``|(M^-1)_ji|`` over fresh
    random configurations, and the arm's own model keeps the sampled table."""
    settings = ExecutorSettings(plant="panda", payload_mass_kg=mass_kg,
                                payload_com_m=(0.0, 0.0, 0.05), payload_known=True)
    model = controller_model(settings)
    assert pin.computeTotalMass(model.model) == pytest.approx(
        pin.computeTotalMass(robot.model) + mass_kg, rel=1e-9)
    bound = np.array(inverse_inertia_bound(model.model))
    diagonal = np.diag(INVERSE_INERTIA_BOUND)
    np.testing.assert_allclose(bound, np.sqrt(np.outer(diagonal, diagonal)), rtol=1e-12)
    np.testing.assert_array_equal(inverse_inertia_bound(robot.model), INVERSE_INERTIA_BOUND)
    lim, rng = model.limits, np.random.default_rng(13)
    for _ in range(500):
        q = lim.q_min + rng.random(7) * (lim.q_max - lim.q_min)
        assert np.all(np.abs(_inverse_inertia(model, q)) <= bound)


def test_a_model_lighter_than_the_arm_has_no_bound(robot):
    """Below the arm's mass nothing bounds ``M^-1`` from the table: refused, with the masses."""
    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    model.inertias[7].mass *= 0.5
    with pytest.raises(ValueError, match="lighter than"):
        inverse_inertia_bound(model)


def test_the_tracking_slopes_and_reach_are_the_law_slope_bound(robot):
    """The one-loop slopes equal :func:`law_slope_bound` over ``dq +- (k sigma_v + 2 dt a)``,
    ``R^`` equals ``dt sum_i K_i s^_i (|u_i| + m)`` in NumPy, and the peak-slope reach tried
    first is that sum at ``A alpha / 4``, never below ``R^``."""
    tracking, reserve, a_box = _tracking(robot)
    law, rng = GazFriction(), np.random.default_rng(12)
    half = reserve.band + PREDICT_STEPS * DT * a_box
    for _ in range(300):
        dq = rng.uniform(-1.0, 1.0, 7) * rng.choice([0.02, 0.1, 2.0], 7) - law.phi
        u = rng.uniform(-1.0, 1.0, 7) * a_box
        slopes, reach = tracking.slopes(dq.tolist(), u.tolist())
        expected = law_slope_bound(law, (dq - half).tolist(), (dq + half).tolist())
        np.testing.assert_allclose(slopes, expected, rtol=1e-12, atol=1e-300)
        assert reach == pytest.approx(
            DT * np.sum(np.max(INVERSE_INERTIA_BOUND, axis=0) * expected * (np.abs(u) + 1.2)),
            rel=1e-12)
        peak = DT * np.sum(np.max(INVERSE_INERTIA_BOUND, axis=0) * law.a * law.alpha / 4
                           * (np.abs(u) + 1.2))
        assert tracking.peak_reach(u.tolist()) == pytest.approx(peak, rel=1e-12)
        assert reach <= tracking.peak_reach(u.tolist()) * (1 + 1e-12)


def test_the_tracking_bounds_are_the_braking_ones_and_bound_by_the_reach(robot):
    """In plain floats from the upper triangle, ``(R-, R+)`` equal
    :meth:`FrictionReserve.bounds` (NumPy, whole ``M^-1``) at the tracking box, the offset is
    ``M^-1 df``, and the cheap reaches bound both on every row: ``max(R-, R+) <= R^``,
    ``|M^-1 df| <= F^``, their sum within the per-row reach, which is within ``R^ + F^``."""
    tracking, reserve, a_box = _tracking(robot)
    lim, law, rng = robot.limits, GazFriction(), np.random.default_rng(13)
    for _ in range(200):
        q = lim.q_min + rng.random(7) * (lim.q_max - lim.q_min)
        minv = _inverse_inertia(robot, q)
        dq = rng.uniform(-0.2, 0.2, 7) - law.phi
        u = rng.uniform(-1.0, 1.0, 7) * a_box
        change = rng.normal(0.0, 0.05, 7)
        slopes, reach = tracking.slopes(dq.tolist(), u.tolist())
        r_minus, r_plus, offset = tracking.bounds(_upper(minv), slopes, u.tolist(),
                                                  change.tolist())
        e_minus, e_plus = reserve.bounds(minv, dq.tolist(), u.tolist(), 1.2, a_box.tolist())
        np.testing.assert_allclose(r_minus, e_minus, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(r_plus, e_plus, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(offset, minv @ change, rtol=1e-12, atol=1e-14)
        assert max(max(r_minus), max(r_plus)) <= reach
        assert np.max(np.abs(minv @ change)) <= tracking.feedforward_reach(change.tolist())
        rows = np.array(tracking.row_reach(slopes, u.tolist(), change.tolist()))
        weight = DT * np.array(slopes) * (np.abs(u) + 1.2) + np.abs(change)
        np.testing.assert_allclose(rows, np.array(INVERSE_INERTIA_BOUND) @ weight, rtol=1e-12)
        ff_part = np.abs(minv @ change)
        assert np.all(np.maximum(r_minus, r_plus) + ff_part <= rows * (1 + 1e-12))
        assert np.all(rows <= reach + tracking.feedforward_reach(change.tolist()) + 1e-12)


def test_the_tracking_bounds_hold_the_friction_change_by_brute_force(robot):
    """The friction's change between two steps with the law itself, for true velocities
    anywhere in the band and accelerations within the margin of the previous command, lies
    within ``[-R+, R-]`` of the tracking bounds; and a joint alone at the law's peak reaches
    its own bound."""
    tracking, reserve, a_box = _tracking(robot, margin=0.4)
    lim, law, rng = robot.limits, GazFriction(), np.random.default_rng(14)
    for minv, v_hat, u, change in _friction_changes(robot, law, rng, a_box, reserve.band, 0.4):
        slopes, _ = tracking.slopes(v_hat.tolist(), u.tolist())
        r_minus, r_plus, _ = (np.array(r) for r in tracking.bounds(_upper(minv), slopes,
                                                                   u.tolist(), None))
        assert np.all(change <= r_minus + 1e-12) and np.all(change >= -r_plus - 1e-12)
    minv = _inverse_inertia(robot, 0.5 * (lim.q_min + lim.q_max))
    for j in range(7):
        u = np.zeros(7)
        u[j] = a_box[j]
        slopes, _ = tracking.slopes((-law.phi).tolist(), u.tolist())
        r_minus, _, _ = tracking.bounds(_upper(minv), slopes, u.tolist(), None)
        v = -law.phi - 0.5 * u * DT
        change = minv @ (law.torque(v + u * DT) - law.torque(v))
        assert change[j] <= r_minus[j] + 1e-12
        assert change[j] >= 0.99 * r_minus[j] - 0.4 * DT * np.sum(np.abs(minv[j]) * law.a
                                                                   * law.alpha / 4)


def _tracking_control(robot, noise, friction=False):
    """The joint control as the loop builds it on the panda plant under noise, reset after
    the deficit sensing is attached (as the loop's start does)."""
    obs = AccelerationObserver(DT, [8.7, 8.7, 8.7, 8.7, 1.2, 1.2, 1.2], delay_periods=1)
    est = DeficitKalmanFilter(noise, 2.0, DT, np.random.default_rng(0),
                              deficit_step_std=DEFICIT_STEP_STD)
    margins = noise_margins(noise, est.gain, obs.time_constant, DT)
    control = JointTorqueControl(robot, 2500.0, 100.0, DT, GazFriction() if friction else None,
                                 1000.0, obs, *margins)
    DeficitSensing(est, obs, robot.model, robot.data)
    control.reset()
    return control


def _random_tick(robot, control, rng):
    """A tracking tick near rest with the previous command, sent acceleration and observer
    state drawn at random, the new command near or far from the previous one; returns ``(u, q,
    dq)`` for the reserve."""
    lim, law = robot.limits, GazFriction()
    a_box = np.array(control.a_max)
    q = lim.q_min + rng.random(7) * (lim.q_max - lim.q_min)
    dq = rng.uniform(-0.1, 0.1, 7) * rng.choice([1.0, 10.0]) - law.phi
    control.u = (rng.uniform(-1.0, 1.0, 7) * a_box * rng.choice([0.05, 0.5, 1.0])).tolist()
    control.observer.z = rng.normal(0.0, 1.0, 7).tolist()
    control.observer.source.deficit = (np.array(control.observer.z)
                                       + rng.normal(0.0, 0.3, 7)).tolist()
    control.sent = (np.array(control.u) + np.array(control.observer.z)
                    + rng.normal(0.0, 0.05, 7)).tolist()
    jdt = np.array([p[1] for p in control._joints])
    u = np.clip(np.array(control.u) + rng.uniform(-1.0, 1.0, 7) * jdt
                * rng.choice([0.02, 0.3, 1.0]), -a_box, a_box)
    return u.tolist(), q.tolist(), dq.tolist()


def test_the_tracking_cut_keeps_the_sent_change_within_the_reserved_box(robot):
    """Independently of the cut's code: with ``R-``, ``R+`` from :meth:`FrictionReserve.bounds`
    (NumPy) and the feedforward's change ``M^-1 df`` from the law, the cut command's sent
    change ``u + z_next - c_prev + M^-1 df`` lies in ``[-j dt + R-, j dt - R+]`` on every joint
    where that box meets the acceleration bound (else at the bound nearer), and the commands
    the cheap test passes are the ones the exact cut leaves (bit for bit)."""
    rng = np.random.default_rng(15)
    law = GazFriction()
    cut_seen = passed = 0
    for friction in (False, True):
        control = _tracking_control(robot, 3e-3, friction)
        exact = _tracking_control(robot, 3e-3, friction)
        exact._tracking.slopes = lambda dq, u, f=exact._tracking.slopes: (f(dq, u)[0], np.inf)
        for _ in range(300):
            u, q, dq = _random_tick(robot, control, rng)
            ff_prev = law.torque(rng.uniform(-0.05, 0.05, 7)) if friction else None
            ff = ff_prev + rng.normal(0.0, 0.02, 7) if friction else None
            for c in (control, exact):
                if c is exact:
                    c.u, c.sent = list(control.u), list(control.sent)
                    c.observer.z = list(control.observer.z)
                    c.observer.source.deficit = list(control.observer.source.deficit)
                c._ff_prev = None if ff_prev is None else ff_prev.tolist()
            got, ref = list(u), list(u)
            was_cut = control._within_tracking_reserve(got, q, dq, ff)
            exact._within_tracking_reserve(ref, q, dq, ff)
            assert _bits_equal(got, ref)
            passed += control._tracking_box is not None
            cut_seen += was_cut
            minv = _inverse_inertia(robot, np.array(q))
            r_minus, r_plus = (np.array(r) for r in control.friction_reserve.bounds(
                minv, dq, control.u, control.acceleration_margin, control.a_max))
            obs = control.observer
            z, w = np.array(obs.z), np.array(obs.source.deficit)
            d = z + obs.smoothing * (w - z) - np.array(control.sent)
            if friction:
                d = d + minv @ (ff - ff_prev)
            jdt = np.array([p[1] for p in control._joints])
            a = np.array(control.a_max)
            change = np.array(got) + d
            bottom, top = -jdt + r_minus, jdt - r_plus
            inside = (change >= bottom - 1e-9) & (change <= top + 1e-9)
            at_bound = np.isclose(np.abs(got), a, rtol=1e-12)
            assert np.all(inside | at_bound)
    assert cut_seen > 25 and passed > 50, (cut_seen, passed)


def _bits_equal(a, b) -> bool:
    return np.asarray(a, dtype=float).tobytes() == np.asarray(b, dtype=float).tobytes()


def test_only_noisy_tracking_reserves_the_friction(robot):
    """Noise-free (the observer differencing the velocity) and without an observer the control
    builds no tracking reserve, so those commands run no extra code; under noise it is built at
    :meth:`reset` once the deficit filter is attached, from the same filter as the brake's."""
    assert _noisy_control(robot, 0.0)._tracking is None
    assert JointTorqueControl(robot, 400.0, 40.0, DT)._tracking is None
    unreset = _noisy_control(robot, 3e-3)
    assert unreset._tracking is None          # the sensing is attached after construction
    control = _tracking_control(robot, 1e-3)
    assert control._tracking is not None and control.friction_reserve is not None
    assert control._tracking.margin == control.acceleration_margin
    control.braking(BRAKE_FRACTION)
    assert control._tracking_bounds() is None  # the braking boxes set their own on a tick


def _executed_jerk_ratio(result, robot) -> float:
    """The largest executed joint jerk over its limit, from the simulator's velocities alone:
    second differences of ``dq`` over ``dt^2`` (independent of the summary's derived fields)."""
    dq = result.log["dq"]
    jerk = np.diff(dq, n=2, axis=0) / DT**2
    return float(np.max(np.abs(jerk) / robot.limits.j_max))


def _table_touch(robot, noise, seed, **settings):
    """The shipped table touch on the panda plant at ``noise`` (rad), its seed and settings."""
    return execute(load_plan(TABLE_TOUCH), ExecutorSettings(
        plant="panda", plots=False, seed=seed, measurement_noise_std=noise, **settings),
        robot=robot)


@pytest.mark.slow
@pytest.mark.parametrize("settings", [{"mismatch": 0.3}, {"friction_feedforward": True}],
                         ids=["mismatch", "friction_feedforward"])
def test_table_touch_at_three_milliradians_keeps_the_jerk_limit(robot, settings):
    """The two runs whose finish phase crossed joint 6's jerk limit without the tracking
    reserve (1.007x with ``--mismatch 0.3``, 1.034x with the friction feedforward, seed 3):
    every executed jerk within its limit, the run ``ok``, tracking as before (0.701, 0.706 mm
    RMS)."""
    result = _table_touch(robot, 3e-3, 3, **settings)
    s = result.summary
    assert s["status"] == "ok" and s["n_limit_violations"] == 0
    assert s["joint_jerk_peak_ratio"] <= 1.0
    assert _executed_jerk_ratio(result, robot) <= 1.0
    assert s["tracking_rms_mm"] < 0.75


@pytest.mark.slow
def test_noisy_table_touch_keeps_the_jerk_limit_over_random_draws(robot):
    """Seeded draws at 0.5, 1 and 3 mrad of encoder noise, each with a mismatch up to 0.1 (the
    plant's inertia then differs from the model's by up to 10 %, which the reserve does not
    cover: docs/design.md), a random seed and the friction feedforward on or off: every run
    ``ok`` with every executed jerk within its limit."""
    rng = np.random.default_rng(2027)
    for noise in (5e-4, 1e-3, 3e-3):
        mismatch, seed = float(rng.uniform(0.0, 0.1)), int(rng.integers(1000))
        feedforward = bool(rng.integers(2))
        result = _table_touch(robot, noise, seed, mismatch=mismatch,
                              friction_feedforward=feedforward)
        draw = (noise, mismatch, seed, feedforward)
        assert result.summary["status"] == "ok", draw
        assert result.summary["limit_violations"]["joint_jerk"] == 0, draw
        assert _executed_jerk_ratio(result, robot) <= 1.0, draw
