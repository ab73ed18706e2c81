"""Measurement noise and the velocity estimate: the estimator against its theory, and runs under
noise that end ``ok`` or on a named fault, within every limit."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from executor.execution import execute
from executor.plan import Plan, load_plan
from executor.sensing import EncoderKalmanFilter, IdealSensing, kalman_gain, make_estimator
from executor.settings import ExecutorSettings
from executor.status import FAULTS
from tests.executor_helpers import CIRCLE, STOP_RATIOS, TABLE_TOUCH

NOISE_LEVELS = (1e-4, 5e-4, 1e-3, 3e-3)


def riccati_by_iteration(sigma: float, sigma_a: float, dt: float, n: int = 200_000):
    """The filter's prior covariance by iterating the Riccati recursion (no DARE solver)."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([[dt * dt], [dt]])
    Q = sigma_a**2 * B @ B.T
    P = np.eye(2) * sigma**2
    for _ in range(n):
        S = P[0, 0] + sigma**2
        K = P[:, :1] / S
        P_post = P - K @ P[:1, :]
        P_next = F @ P_post @ F.T + Q
        if np.allclose(P_next, P, rtol=1e-13, atol=0):
            break
        P = P_next
    return P, (P[:, 0] / (P[0, 0] + sigma**2))


@pytest.mark.parametrize("sigma", [1e-4, 3e-3])
def test_kalman_gain_is_the_riccati_fixed_point(sigma):
    _, K = riccati_by_iteration(sigma, 2.0, 1e-3)
    np.testing.assert_allclose(kalman_gain(sigma, 2.0, 1e-3), K, rtol=1e-6)


def test_the_filter_reaches_its_predicted_error_and_beats_differencing():
    """On the filter's own model (white unknown acceleration), the estimate errors have the
    spread the Riccati solution predicts; the velocity error is far below that of differencing
    the readings (sigma sqrt(2) / dt)."""
    sigma, sigma_a, dt, n = 1e-3, 2.0, 1e-3, 40_000
    rng = np.random.default_rng(0)
    est = EncoderKalmanFilter(sigma, sigma_a, dt, np.random.default_rng(1), n_joints=1)
    P, _ = riccati_by_iteration(sigma, sigma_a, dt)
    kq, kv = est.gain
    P_post = P - np.outer([kq, kv], P[0])
    q, v = 0.3, 0.0
    est.reset([q], [v])
    u_known = 0.5 * np.sin(np.arange(n) * dt * 3.0)  # a commanded motion the filter is told
    errors = np.empty((n, 2))
    readings = np.empty(n)
    for k in range(n):
        a = u_known[k] + sigma_a * rng.standard_normal()
        v += a * dt
        q += v * dt
        q_hat, v_hat = est.observe([q], [v], [u_known[k]])
        errors[k] = q_hat[0] - q, v_hat[0] - v
        readings[k] = est.last_reading[0]
    spread = errors[n // 10:].std(axis=0)
    np.testing.assert_allclose(spread, np.sqrt(np.diag(P_post)), rtol=0.1)
    assert np.abs(errors[n // 10:].mean(axis=0)).max() < 0.2 * spread.max()
    differenced = np.diff(readings) / dt
    assert spread[1] < 0.01 * np.std(differenced)
    assert np.std(readings - readings.mean()) > 0  # it did read noise


def test_ideal_sensing_and_the_factory():
    assert isinstance(make_estimator(0.0, 2.0, 1e-3, np.random.default_rng(0)), IdealSensing)
    est = make_estimator(1e-3, 2.0, 1e-3, np.random.default_rng(0))
    assert isinstance(est, EncoderKalmanFilter)
    q, dq = [0.1] * 7, [0.2] * 7
    assert IdealSensing().observe(q, dq, [0.0] * 7) == (q, dq)


def _plans():
    return {"circle": load_plan(CIRCLE), "table_touch": load_plan(TABLE_TOUCH)}


@pytest.mark.parametrize("sigma", NOISE_LEVELS)
@pytest.mark.parametrize("name", ["circle", "table_touch"])
def test_noisy_runs_are_ok_or_a_named_fault_within_every_limit(robot, name, sigma):
    plan = _plans()[name]
    result = execute(plan, ExecutorSettings(plots=False, measurement_noise_std=sigma, seed=3),
                     robot=robot)
    s = result.summary
    assert s["status"] == "ok" or s["status"] in FAULTS, s["message"]
    assert s["n_limit_violations"] == 0, s["limit_violations"]
    for key in STOP_RATIOS:
        assert s[key] <= 1.0, key
    assert s["estimator"]["kind"] == "kalman"
    # The controller acted on an estimate, not on the readings: its errors are a fraction of
    # the noise, in position and (against differencing, sigma sqrt 2 / dt) in velocity.
    assert s["estimate_rms_rad"] < 0.5 * sigma
    assert s["estimate_velocity_rms_rad_s"] < 0.05 * sigma * np.sqrt(2) * s["rate_hz"]
    # Noise alone does not stop a plan the arm can follow.
    assert s["status"] == "ok", s["message"]


def test_holding_still_under_the_largest_noise_raises_no_fault(robot):
    """Three seconds at rest with 3 mrad of encoder noise: no false joint_limit or
    unreachable, the arm stays put (docs/design.md: the issue's false fault while settling)."""
    p = np.array([0.45, 0.0, 0.45])
    plan = Plan([0.0, 3.0], [p, p])
    result = execute(plan, replace(ExecutorSettings(plots=False), measurement_noise_std=3e-3,
                                   settle_s=1.0), robot=robot)
    assert result.ok, result.summary["message"]
    assert result.summary["tracking_max_mm"] < 3.0
    assert np.abs(result.log["dq"]).max() < 0.05
