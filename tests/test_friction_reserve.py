"""The friction's change reserved in the braking jerk box under noise: the law's slope bound
against finite differences, the reserve against a brute-force sampling of the friction's
change, its feasibility, and the noise-free path left alone."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from executor.brake import BRAKE_FRACTION
from executor.braking_box import PREDICT_STEPS
from executor.deficit_sensing import DeficitSensing
from executor.disturbance import AccelerationObserver
from executor.friction_reserve import FrictionReserve, friction_reserve_for, law_slope_bound
from executor.joint_control import BRAKE_HEADROOM, COMMAND_MARGIN, JointTorqueControl
from executor.noise_margin import MARGIN_SIGMAS, velocity_noise_std
from executor.plant_friction import GazFriction
from executor.sensing import DEFICIT_STEP_STD, DeficitKalmanFilter

DT = 1e-3


def _inverse_inertia(robot, q):
    m = pin.computeMinverse(robot.model, robot.model.createData(), q)
    return np.triu(m) + np.triu(m, 1).T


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
    reach = PREDICT_STEPS * DT * a_box
    for _ in range(60):
        q = lim.q_min + rng.random(7) * (lim.q_max - lim.q_min)
        minv = _inverse_inertia(robot, q)
        v_hat = rng.uniform(-0.15, 0.15, 7)
        u = rng.uniform(-1.0, 1.0, 7) * a_box
        r_minus, r_plus = (np.array(r) for r in reserve.bounds(minv, v_hat, u, margin, a_box))
        band = MARGIN_SIGMAS * std
        a = u + rng.uniform(-margin, margin, (400, 7))       # rows: samples
        # The two velocities the change is taken between, both within the band.
        v = v_hat + rng.uniform(-1.0, 1.0, (400, 7)) * (band + reach - np.abs(a) * DT)
        change = (law.torque(v + a * DT) - law.torque(v)) @ minv.T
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
