"""The minimum-jerk stroke synthesis the synthetic tasks share (scenarios/tasks/strokes.py)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import Polynomial
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import make_interp_spline

from scenarios.errors import ScenarioInputError
from scenarios.tasks.strokes import StrokePlan, minimum_jerk, plan_strokes, record


def test_minimum_jerk_matches_quintic_spline_with_rest_boundary_conditions():
    # scipy's quintic interpolant from 0 to 1 with zero end velocity/acceleration is the same curve.
    spline = make_interp_spline(
        [0.0, 1.0], [0.0, 1.0], k=5, bc_type=([(1, 0.0), (2, 0.0)], [(1, 0.0), (2, 0.0)])
    )
    tau = np.linspace(0.0, 1.0, 101)
    for order in range(3):
        np.testing.assert_allclose(minimum_jerk(tau, order), spline(tau, order), atol=1e-10)
    assert minimum_jerk(np.array([-0.5]))[0] == 0.0 and minimum_jerk(np.array([1.5]))[0] == 1.0
    assert minimum_jerk(np.array([-0.5, 1.5]), 1).tolist() == [0.0, 0.0]


def test_minimum_jerk_is_a_jerk_minimum_among_rest_to_rest_profiles():
    s = Polynomial([0, 0, 0, 10, -15, 6])
    bump = Polynomial.fromroots([0, 0, 0, 1, 1, 1])  # keeps s, s', s'' at both ends

    def jerk_cost(p: Polynomial) -> float:
        integral = (p.deriv(3) ** 2).integ()
        return integral(1.0) - integral(0.0)

    base = jerk_cost(s)
    assert base == pytest.approx(720.0)
    for eps in (-1.0, -0.1, -1e-3, 1e-3, 0.1, 1.0):
        assert jerk_cost(s + eps * bump) > base
    tau = np.linspace(0, 1, 11)
    np.testing.assert_allclose(minimum_jerk(tau), s(tau), atol=1e-12)


def test_stroke_plan_derivatives_match_numerical_ones():
    rng = np.random.default_rng(0)
    via = rng.uniform(-0.1, 0.1, (6, 3))
    plan = plan_strokes(via, rng, overlap=0.5)
    t = np.linspace(0.0, plan.end_time + 0.2, 20001)
    y, v, a = (plan.evaluate(t, k) for k in range(3))
    np.testing.assert_allclose(cumulative_trapezoid(v, t, axis=0, initial=0) + y[0], y, atol=1e-7)
    np.testing.assert_allclose(cumulative_trapezoid(a, t, axis=0, initial=0) + v[0], v, atol=1e-6)
    np.testing.assert_allclose(np.gradient(y, t, axis=0)[1:-1], v[1:-1], atol=1e-5)
    np.testing.assert_allclose(y[0], via[0], atol=1e-15)
    np.testing.assert_allclose(y[-1], via[-1], atol=1e-12)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-12)


def test_strokes_without_overlap_stop_exactly_at_each_via_point():
    rng = np.random.default_rng(1)
    via = rng.uniform(-0.2, 0.2, (5, 3))
    plan = plan_strokes(via, rng, overlap=0.0, overlap_jitter=0.0)
    ends = plan.onsets + plan.durations
    np.testing.assert_allclose(plan.onsets[1:], ends[:-1], rtol=1e-12)
    np.testing.assert_allclose(plan.evaluate(ends), via[1:], atol=1e-12)
    np.testing.assert_allclose(plan.evaluate(ends, 1), 0.0, atol=1e-12)
    # A single stroke peaks at 1.875 times its average speed, at mid-stroke.
    single = StrokePlan(via[:2], np.zeros(1), np.array([2.0]))
    peak = np.linalg.norm(single.evaluate(np.array([1.0]), 1))
    assert peak == pytest.approx(1.875 * np.linalg.norm(via[1] - via[0]) / 2.0)


def test_at_the_end_of_each_stroke_only_the_next_one_is_under_way():
    rng = np.random.default_rng(9)
    for _ in range(20):
        via = rng.uniform(-0.2, 0.2, (8, 3))
        plan = plan_strokes(via, rng, overlap=rng.uniform(0, 0.5, 6), overlap_jitter=0.1)
        ends = (plan.onsets + plan.durations)[:-1]
        tau = (ends - plan.onsets[1:]) / plan.durations[1:]
        assert (tau >= 0).all() and (tau <= 0.5 + 1e-12).all()
        expected = via[1:-1] + minimum_jerk(tau)[:, None] * np.diff(via, axis=0)[1:]
        np.testing.assert_allclose(plan.evaluate(ends), expected, atol=1e-12)


def test_plan_strokes_timing_follows_lengths_and_overlaps():
    via = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.1, 0.3, 0], [0.1, 0.3, 0.2]])
    overlap = np.array([0.2, 0.5])
    plan = plan_strokes(
        via,
        np.random.default_rng(2),
        mean_speed=0.25,
        base_duration=0.2,
        overlap=overlap,
        speed_jitter=0.0,
        overlap_jitter=0.0,
    )
    np.testing.assert_allclose(plan.durations, 0.2 + np.array([0.1, 0.3, 0.2]) / 0.25)
    shorter = np.minimum(plan.durations[:-1], plan.durations[1:])
    np.testing.assert_allclose(np.diff(plan.onsets), plan.durations[:-1] - overlap * shorter)
    for bad in ({"overlap": 0.6}, {"mean_speed": 0.0}, {"overlap": [0.1, 0.2, 0.3]}):
        with pytest.raises(ScenarioInputError):
            plan_strokes(via, np.random.default_rng(0), **bad)
    with pytest.raises(ScenarioInputError):
        plan_strokes(np.array([[0.0, np.nan, 0.0], [1.0, 0, 0]]), np.random.default_rng(0))
    with pytest.raises(ScenarioInputError):
        minimum_jerk(np.zeros(3), order=3)


def test_record_samples_at_the_rate_and_adds_the_requested_noise():
    rng = np.random.default_rng(3)
    plan = plan_strokes(rng.uniform(0, 0.3, (4, 3)), rng)
    t, y = record(plan, np.random.default_rng(4), rate=50.0, hold=0.3, noise_std=0.0)
    np.testing.assert_allclose(np.diff(t), 0.02)
    assert t[0] == 0.0 and plan.end_time + 0.3 - 0.02 < t[-1] <= plan.end_time + 0.3
    _, noisy = record(plan, np.random.default_rng(4), rate=50.0, hold=0.3, noise_std=1e-3)
    residual = (noisy - y).ravel()
    assert residual.std() == pytest.approx(1e-3, rel=0.1)
    assert abs(residual.mean()) < 3 * 1e-3 / np.sqrt(residual.size)
