"""The deficit filter of the realistic plant's sensing (executor.sensing.DeficitKalmanFilter)
and its noise margins, each against an independent computation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from executor.disturbance import OBSERVER_TIME_CONSTANT_S
from executor.noise_margin import observer_noise_std
from executor.sensing import (
    DeficitKalmanFilter,
    EncoderKalmanFilter,
    deficit_gain_schedule,
    deficit_kalman_gain,
    deficit_transition,
)

DT = 1e-3


def _riccati_iteration(sigma, accel_std, step_std, n):
    """The filter's gain after ``n`` ticks of the covariance recursion from the identity."""
    F = deficit_transition(DT)
    B = np.array([DT * DT, DT, 0.0])
    Q = accel_std**2 * np.outer(B, B) + np.diag([0.0, 0.0, step_std**2])
    P = np.eye(3)
    for _ in range(n):
        Pp = F @ P @ F.T + Q
        K = Pp[:, 0] / (Pp[0, 0] + sigma**2)
        P = Pp - np.outer(K, Pp[0])
    return K


@pytest.mark.parametrize("sigma", [1e-4, 1e-3, 3e-3])
def test_steady_gain_is_the_limit_of_the_covariance_recursion(sigma):
    steady = np.array(deficit_kalman_gain(sigma, 2.0, 0.05, DT))
    np.testing.assert_allclose(_riccati_iteration(sigma, 2.0, 0.05, 20000), steady, rtol=1e-6)
    schedule = deficit_gain_schedule(sigma, 2.0, 0.05, DT)
    assert 0 < len(schedule) < 2000
    # The schedule starts by trusting the first reading half (equal variances) and ends near
    # the steady gain.
    assert schedule[0][0] == pytest.approx(0.5, abs=1e-3)
    np.testing.assert_allclose(schedule[-1], steady, rtol=2e-3)


def _arm(n, w, rng):
    """A joint accelerating at ``u`` less a constant deficit ``w`` (the filter's own integration
    order), ``u`` a random smooth command."""
    u = 3.0 * np.sin(np.arange(n) * DT * 2 * np.pi * 0.7) + rng.normal(0, 0.1, n)
    q, v, qs, vs = 0.0, 0.0, [], []
    for k in range(n):
        v += (u[k] - w) * DT
        q += v * DT
        qs.append(q)
        vs.append(v)
    return u, np.array(qs), np.array(vs)


def test_a_constant_deficit_is_estimated_and_leaves_the_velocity_unbiased():
    """Against the filter of the command alone, which a deficit it does not model biases."""
    sigma, w, n = 1e-3, 6.0, 4000
    u, qs, vs = _arm(n, w, np.random.default_rng(1))
    plain = EncoderKalmanFilter(sigma, 2.0, DT, np.random.default_rng(2), 1)
    deficit = DeficitKalmanFilter(sigma, 2.0, DT, np.random.default_rng(2), 1, 0.05)
    for f in (plain, deficit):
        f.reset([0.0], [0.0])
    err_plain, err_deficit, w_hat = [], [], []
    for k in range(1, n):
        err_plain.append(plain.observe([qs[k]], [vs[k]], [u[k]])[1][0] - vs[k])
        err_deficit.append(deficit.observe([qs[k]], [vs[k]], [u[k]])[1][0] - vs[k])
        w_hat.append(deficit.deficit[0])
    tail = slice(2000, None)
    assert abs(np.mean(w_hat[tail]) - w) < 0.1
    assert abs(np.mean(err_deficit[tail])) < 0.003
    assert np.mean(err_plain[tail]) > 10 * abs(np.mean(err_deficit[tail]))


@pytest.mark.parametrize("sigma", [1e-3, 3e-3])
def test_the_observer_noise_of_the_deficit_filter_matches_a_simulation(sigma):
    """The Lyapunov std of the observer's low-pass of the filter's deficit (and of its change
    per tick) against a long simulation of an arm at rest."""
    n = 200000
    rng = np.random.default_rng(3)
    f = DeficitKalmanFilter(sigma, 2.0, DT, rng, 1, 0.05)
    f.reset([0.0], [0.0])
    beta = DT / (OBSERVER_TIME_CONSTANT_S + DT)
    z, zs = 0.0, np.empty(n)
    for k in range(n):
        f.observe([0.0], [0.0], [0.0])
        z += beta * (f.deficit[0] - z)
        zs[k] = z
    zs = zs[5000:]
    std, rate_std = observer_noise_std(sigma, f.gain, OBSERVER_TIME_CONSTANT_S, DT)
    assert np.std(zs) == pytest.approx(std, rel=0.08)
    assert np.std(np.diff(zs)) == pytest.approx(rate_std, rel=0.05)


def test_the_sensing_model_predicts_the_realistic_plant(robot):
    """With the filter's state set to the plant's, the prediction ``ABA(q, dq, tau - tau_f(dq))``
    (the acting torque, the identified friction law) is the acceleration the panda plant then
    executes: its velocity change over the step (to PyBullet's agreement with Pinocchio,
    ~1e-4 rad/s^2), where leaving the friction out misses by more than 0.1 rad/s^2."""
    from executor.deficit_sensing import DeficitSensing
    from executor.plants import controller_observer, panda_plant
    from executor.settings import ExecutorSettings

    settings = ExecutorSettings(plant="panda", plots=False)
    observer = controller_observer(settings, robot, DT)
    est = DeficitKalmanFilter(1e-4, 2.0, DT, np.random.default_rng(0), 7, 0.05)
    sensing = DeficitSensing(est, observer, robot.model, robot.data)
    rng = np.random.default_rng(4)
    lim = robot.limits
    with panda_plant(settings, robot) as plant:
        plant.reset((0.5 * (lim.q_min + lim.q_max)).tolist())
        q, dq = plant.state()
        est.reset(q, dq)
        errors, misses = [], []
        for k in range(60):
            tau = (rng.uniform(-0.3, 0.3, 7) * lim.tau_max).tolist()
            for _ in range(observer.delay_periods + 1 if k == 0 else 1):
                observer.sent([0.0] * 7)  # an acting command exists (its value is not read)
            applied = plant.step(tau)
            q_new, dq_new = plant.state()
            est._q, est._dq = list(q), list(dq)
            sensing.observe(q_new, dq_new, applied, [0.0] * 7)
            if k > 2:
                done = (np.array(dq_new) - np.array(dq)) / DT
                errors.append(np.abs(np.array(sensing.predicted) - done).max())
                frictionless = pin.aba(robot.model, robot.data, np.array(q), np.array(dq),
                                       np.array(applied))
                misses.append(np.abs(frictionless - done).max())
            q, dq = q_new, dq_new
    assert max(errors) < 1e-3
    assert min(misses) > 0.1
