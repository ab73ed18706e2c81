"""The margin for the observer's noise: its closed form against a simulation of the filters,
and the command boxes it narrows (exactly today's without noise)."""

from __future__ import annotations

import numpy as np
import pytest

from executor.brake import BRAKE_FLOOR, BRAKE_FRACTION
from executor.disturbance import OBSERVER_TIME_CONSTANT_S, AccelerationObserver
from executor.errors import SettingsError
from executor.joint_control import BRAKE_HEADROOM, COMMAND_MARGIN, JointTorqueControl
from executor.noise_margin import (
    MARGIN_SIGMAS,
    estimate_noise_std,
    estimator_noise_std,
    noise_margins,
    observer_noise_std,
    velocity_noise_std,
)
from executor.sensing import DEFICIT_STEP_STD, DeficitKalmanFilter, EncoderKalmanFilter, kalman_gain

DT = 1e-3


def _observer_on_pure_noise(sigma: float, n: int, joints: int = 24, seed: int = 0
                            ) -> np.ndarray:
    """``z`` (ticks x joints) of the real estimator and observer on joints held still, nothing
    commanded (the arm does exactly what is sent, so every deficit the observer sees is noise);
    the joints are independent copies of one joint."""
    est = EncoderKalmanFilter(sigma, 2.0, DT, np.random.default_rng(seed), n_joints=joints)
    obs = AccelerationObserver(DT, [1e9] * joints, OBSERVER_TIME_CONSTANT_S, delay_periods=1)
    rest, inertia = [0.0] * joints, np.eye(joints)
    _, dq = est.reset(rest, rest)
    z = np.empty((n, joints))
    for k in range(n):
        z[k] = obs.update(dq, inertia)
        obs.sent(rest)
        _, dq = est.observe(rest, rest, rest)
    return z


@pytest.mark.parametrize("sigma", [1e-4, 3e-3])
def test_the_closed_form_std_is_the_simulated_one(sigma):
    """Lyapunov solution against the estimator's and the observer's own code (not the linear
    model the closed form is built on): 24 joints x 5000 ticks, the first 1000 dropped (the
    filter starts at rest, the observer at 0)."""
    z = _observer_on_pure_noise(sigma, 6000)[1000:]
    std, rate_std = observer_noise_std(sigma, kalman_gain(sigma, 2.0, DT),
                                       OBSERVER_TIME_CONSTANT_S, DT)
    assert np.std(z) == pytest.approx(std, rel=0.03)
    assert np.std(np.diff(z, axis=0)) == pytest.approx(rate_std, rel=0.02)
    assert abs(np.mean(z)) < 0.05 * std
    # Not a trivial zero: the noise the margin is for is tenths of a rad/s^2.
    assert 0.1 < std < 1.0


def test_the_std_grows_with_a_faster_observer():
    """The observer is a low-pass of the filter's innovation: a shorter T passes more of it.
    T = 0: ``z_k = -k_dq r_k / dt``, the innovation's variance summed from its impulse
    response to the noise (``r_k = n_k - H F e_{k-1}``, ``e_k = (F - K H F) e_{k-1} + K n_k``);
    below the filter's own ``P00 + sigma^2``, which counts an unknown acceleration that a
    joint held still does not have."""
    sigma = 1e-3
    gain = kalman_gain(sigma, 2.0, DT)
    stds = [observer_noise_std(sigma, gain, t, DT)[0] for t in (0.03, 0.01, 0.002)]
    assert stds[0] < stds[1] < stds[2]
    F, K = np.array([[1.0, DT], [0.0, 1.0]]), np.array(gain)
    closed = F - np.outer(K, F[0])
    h, e = [1.0], K.copy()
    for _ in range(20_000):
        h.append(-F[0] @ e)
        e = closed @ e
    innovation_std = sigma * np.sqrt(np.sum(np.square(h)))
    assert observer_noise_std(sigma, gain, 0.0, DT)[0] == pytest.approx(
        gain[1] * innovation_std / DT, rel=1e-9)
    assert innovation_std**2 < sigma**2 / (1.0 - gain[0])  # k_q = P00 / (P00 + sigma^2)


def test_no_noise_no_margin_and_bad_input_is_refused():
    gain = kalman_gain(1e-3, 2.0, DT)
    assert noise_margins(0.0, gain, 0.01, DT) == (0.0, 0.0)
    assert noise_margins(1e-3, None, 0.01, DT) == (0.0, 0.0)
    std, rate_std = observer_noise_std(1e-3, gain, 0.01, DT)
    assert noise_margins(1e-3, gain, 0.01, DT) == (MARGIN_SIGMAS * std,
                                                   MARGIN_SIGMAS * rate_std / DT)
    for args in ((-1e-3, gain, 0.01, DT), (1e-3, gain, -0.01, DT), (1e-3, gain, 0.01, 0.0),
                 (1e-3, (1.5, 0.0), 0.01, DT)):
        with pytest.raises(SettingsError):
            observer_noise_std(*args)


def _commands(control, n=400, seed=0):
    """Commands of ``control`` asked for wild accelerations at random states."""
    rng = np.random.default_rng(seed)
    q = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    out = []
    for _ in range(n):
        q_ref = q + rng.normal(0.0, 0.05, 7)
        u, *_ = control.command(q.tolist(), [0.0] * 7, q_ref.tolist(),
                                rng.normal(0, 0.2, 7).tolist(), rng.normal(0, 0.2, 7).tolist())
        out.append(u)
    return np.array(out)


def test_the_margins_narrow_the_acceleration_and_jerk_boxes(robot):
    lim, keep = robot.limits, 1.0 - COMMAND_MARGIN
    margins = (1.5, 900.0)
    u = _commands(JointTorqueControl(robot, 2500.0, 100.0, DT, acceleration_margin=margins[0],
                                     jerk_margin=margins[1]))
    a_box, j_box = keep * lim.a_max - margins[0], keep * lim.j_max - margins[1]
    assert np.all(np.abs(u) <= a_box * (1 + 1e-12))
    assert np.all(np.abs(np.diff(u, axis=0)) <= j_box * DT * (1 + 1e-9))
    assert np.isclose(np.abs(u), a_box).any()  # the narrowed box was reached, not only kept
    plain = _commands(JointTorqueControl(robot, 2500.0, 100.0, DT))
    assert np.abs(plain).max(axis=0) == pytest.approx(keep * lim.a_max)
    # Zero margins are the plain control, bit for bit.
    zero = _commands(JointTorqueControl(robot, 2500.0, 100.0, DT, acceleration_margin=0.0,
                                        jerk_margin=0.0))
    assert np.array_equal(zero, plain)


@pytest.mark.parametrize("margins", [(-0.1, 0.0), (0.0, -1.0), (7.4, 0.0), (0.0, 3700.0)])
def test_margins_that_close_a_box_are_refused(robot, margins):
    with pytest.raises(SettingsError):
        JointTorqueControl(robot, 2500.0, 100.0, DT, acceleration_margin=margins[0],
                           jerk_margin=margins[1])


@pytest.mark.parametrize("margin", [0.0, 1.2])
def test_braking_narrows_the_box_to_the_stop_plus_half_its_headroom(robot, margin):
    """While braking the box is ``min(kept - margin, (fraction + BRAKE_HEADROOM) a_max)``; a
    stop at the full limits keeps the tracking box; :meth:`reset` restores it."""
    lim, keep = robot.limits, 1.0 - COMMAND_MARGIN
    control = JointTorqueControl(robot, 2500.0, 100.0, DT, acceleration_margin=margin)
    tracking = keep * lim.a_max - margin
    assert BRAKE_HEADROOM == pytest.approx(0.5 * (keep - BRAKE_FRACTION))
    control.braking(BRAKE_FRACTION)
    box = np.minimum(tracking, (BRAKE_FRACTION + BRAKE_HEADROOM) * lim.a_max)
    u = _commands(control)
    assert np.all(np.abs(u) <= box * (1 + 1e-12))
    np.testing.assert_allclose(np.abs(u).max(axis=0), box, rtol=1e-12)
    control.braking(1.0)
    np.testing.assert_allclose(np.abs(_commands(control)).max(axis=0), tracking, rtol=1e-12)
    control.braking(BRAKE_FRACTION)
    control.reset()
    np.testing.assert_allclose(np.abs(_commands(control)).max(axis=0), tracking, rtol=1e-12)


@pytest.mark.parametrize("fraction", [BRAKE_FRACTION, 1.0])
def test_braking_with_an_observer_narrows_the_box_by_its_compensation(robot, fraction):
    """With an observer, while braking below the full limits, the box of ``u`` is the braking
    box less ``|z|`` on both sides, never below ``BRAKE_FLOOR`` of the limit: ``u + z`` stays
    in the box wherever ``|z|`` leaves room. An observer with an endless time constant keeps
    the ``z`` set (its update moves it by 1e-12 of the deficit); the box is computed here from
    the limits. This is the path with encoder noise (margins of 1e-12, below the tolerance);
    noise-free the brake bounds the predicted acceleration on top (tests/test_brake.py)."""
    lim, keep = robot.limits, 1.0 - COMMAND_MARGIN
    observer = AccelerationObserver(DT, [1e9] * 7, time_constant=1e9, delay_periods=1)
    control = JointTorqueControl(robot, 2500.0, 100.0, DT, observer=observer,
                                 acceleration_margin=1e-12, jerk_margin=1e-12)
    z = np.array([0.5, -2.0, 4.0, -6.0, 1.0, -12.0, 0.0])
    control.braking(fraction)
    observer.z = z.tolist()
    u = _commands(control)
    box = np.minimum(keep * lim.a_max, (BRAKE_FRACTION + BRAKE_HEADROOM) * lim.a_max)
    if fraction == 1.0:       # a stop at the full limits keeps the tracking box
        expected = keep * lim.a_max
    else:
        expected = np.maximum(box - np.abs(z), np.minimum(box, BRAKE_FLOOR * lim.a_max))
    np.testing.assert_allclose(np.abs(u).max(axis=0), expected, rtol=1e-6)
    if fraction < 1.0:
        room = box - np.abs(z) >= BRAKE_FLOOR * lim.a_max
        assert np.all(np.abs(u + z)[:, room] <= box[room] * (1 + 1e-6))
        assert not room[5]    # joint 6: |z| = 12 of a 17.8 box: held at the floor, 10
    control.reset()
    observer.z = z.tolist()
    np.testing.assert_allclose(np.abs(_commands(control)).max(axis=0), keep * lim.a_max,
                               rtol=1e-6)


def test_the_braking_narrowing_survives_a_torque_rate_cut(robot):
    """The torque-rate limit cuts nearly every braking tick on the realistic plant, and the QP
    that then finds the acceleration keeps the narrowing by ``|z|`` (its acceleration box is
    intersected with it): with a rate limit of 100 N m/s the QP runs on most of the ticks of
    :func:`_commands`, and ``|u|`` stays within the braking box less ``|z|`` (above the
    floor), which a QP on the plain acceleration box leaves (checked by emptying the kept
    bounds)."""
    lim, keep = robot.limits, 1.0 - COMMAND_MARGIN
    z = np.array([0.5, -2.0, 4.0, -6.0, 1.0, -12.0, 0.0])
    box = np.minimum(keep * lim.a_max, (BRAKE_FRACTION + BRAKE_HEADROOM) * lim.a_max)
    expected = np.maximum(box - np.abs(z), np.minimum(box, BRAKE_FLOOR * lim.a_max))

    def braked(keep_bounds: bool):
        observer = AccelerationObserver(DT, [1e9] * 7, time_constant=1e9, delay_periods=1)
        control = JointTorqueControl(robot, 2500.0, 100.0, DT, tau_rate_max=100.0,
                                     observer=observer, acceleration_margin=1e-12,
                                     jerk_margin=1e-12)
        control.braking(BRAKE_FRACTION)
        observer.z = z.tolist()
        if not keep_bounds:
            within = control._within_braking_boxes

            def forgetting(u, dq, q):
                cut = within(u, dq, q)
                control._brake_bounds = None
                return cut

            control._within_braking_boxes = forgetting
        u = _commands(control)
        return u, control.n_torque_limited

    u, n_cut = braked(True)
    assert n_cut > 200
    assert np.all(np.abs(u) <= expected * (1 + 1e-6))
    u_plain, _ = braked(False)
    assert np.any(np.abs(u_plain) > expected * (1 + 1e-3))


@pytest.mark.parametrize("sigma", [1e-3, 3e-3])
def test_the_velocity_error_std_is_the_simulated_one(sigma):
    """:func:`velocity_noise_std` (the Lyapunov equation of the deficit filter's error) against
    the real :class:`DeficitKalmanFilter` on joints held still, nothing acting (its prediction
    is exact, so its velocity is all error), after its gains reached the steady ones."""
    joints, n = 24, 6000
    est = DeficitKalmanFilter(sigma, 2.0, DT, np.random.default_rng(1), n_joints=joints,
                              deficit_step_std=DEFICIT_STEP_STD)
    rest = [0.0] * joints
    est.reset(rest, rest)
    v = np.array([est.observe(rest, rest, rest)[1] for _ in range(n)])[1000:]
    derived = velocity_noise_std(sigma, est.gain, DT)
    assert np.std(v) == pytest.approx(derived, rel=0.05)
    assert velocity_noise_std(0.0, est.gain, DT) == 0.0
    with pytest.raises(SettingsError):
        velocity_noise_std(sigma, est.gain, 0.0)


@pytest.mark.parametrize("sigma", [1e-3, 3e-3])
@pytest.mark.parametrize("deficit", [False, True])
def test_the_position_error_std_is_the_simulated_one(sigma, deficit):
    """:func:`estimate_noise_std`'s position and velocity stds (the Lyapunov equation of the
    filter's error) against the real filters on joints held still, nothing acting: their
    estimate is all error."""
    joints, n = 24, 6000
    rng = np.random.default_rng(2)
    est = (DeficitKalmanFilter(sigma, 2.0, DT, rng, n_joints=joints,
                               deficit_step_std=DEFICIT_STEP_STD) if deficit
           else EncoderKalmanFilter(sigma, 2.0, DT, rng, n_joints=joints))
    rest = [0.0] * joints
    est.reset(rest, rest)
    states = [est.observe(rest, rest, rest) for _ in range(n)][1000:]
    q = np.array([s[0] for s in states])
    v = np.array([s[1] for s in states])
    std_q, std_v = estimate_noise_std(sigma, est.gain, DT)
    assert np.std(q) == pytest.approx(std_q, rel=0.05)
    assert np.std(v) == pytest.approx(std_v, rel=0.05)
    assert 0.0 < std_q < sigma                     # the filter averages the encoder's noise
    assert estimator_noise_std(est, DT) == (std_q, std_v)
    assert estimate_noise_std(0.0, est.gain, DT) == (0.0, 0.0)
