"""Time scaling and ruckig shaping, against closed forms and the limits they promise."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from executor.errors import SettingsError, ShapingError
from executor.limits import CartesianLimits
from executor.plan import Plan, circle_plan
from executor.reference import PlanCurve
from executor.shaping import CartesianShaper
from executor.timescaling import (
    JointPath,
    cartesian_ratios,
    joint_ratios,
    resolve_joint_path,
    time_scaling,
)

PANDA = CartesianLimits(1.7, 13.0, 6500.0)
RATE = 1000.0


def _run_shaper(plan: Plan, limits: CartesianLimits, extra: int = 0, on_reference: bool = False):
    ref = plan.sample(RATE)
    shaper = CartesianShaper(ref, limits)
    if on_reference:
        shaper.reset(ref.position[0], ref.velocity[0], ref.acceleration[0])
    else:
        shaper.reset(ref.position[0])
    n = ref.n_steps + extra
    pos, vel, acc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    pos[0] = ref.position[0]
    if on_reference:
        vel[0], acc[0] = ref.velocity[0], ref.acceleration[0]
    for k in range(1, n):
        s = shaper.step(k)
        pos[k], vel[k], acc[k] = s.position, s.velocity, s.acceleration
    return ref, shaper, pos, vel, acc


def _assert_within(limits: CartesianLimits, vel, acc, dt):
    """Norm limits on velocity and acceleration; per-axis box on the jerk between ticks."""
    v_box, a_box, j_box = limits.per_axis
    assert np.linalg.norm(vel, axis=1).max() <= limits.v_max * (1 + 1e-9)
    assert np.linalg.norm(acc, axis=1).max() <= limits.a_max * (1 + 1e-9)
    assert np.abs(vel).max() <= v_box * (1 + 1e-9)
    assert np.abs(acc).max() <= a_box * (1 + 1e-9)
    # Acceleration is piecewise linear under bounded jerk: its tick-to-tick slope is a mean jerk.
    assert np.abs(np.diff(acc, axis=0)).max() / dt <= j_box * (1 + 1e-6)


# -- time scaling ----------------------------------------------------------------------------


def test_time_scaling_closed_form():
    # Acceleration 4x its limit, order 2: slowing by 2 brings it to the limit (margin 1).
    ts = time_scaling({"v": (1.5, 1), "a": (4.0, 2), "j": (2.0, 3)}, margin=1.0)
    assert ts.factor == pytest.approx(2.0) and ts.binding == "a"
    ts = time_scaling({"v": (1.5, 1), "a": (1.0, 2), "j": (27.0, 3)}, margin=1.0)
    assert ts.factor == pytest.approx(3.0) and ts.binding == "j"
    ts = time_scaling({"v": (2.0, 1)}, margin=0.8)
    assert ts.factor == pytest.approx(2.5)
    assert "2.5" in ts.describe() and "v" in ts.describe()
    feasible = time_scaling({"v": (0.99, 1), "a": (1.0, 2)}, margin=0.5)
    assert feasible.factor == 1.0 and feasible.binding == "none"
    assert "not slowed" in feasible.describe()
    with pytest.raises(SettingsError):
        time_scaling({"v": (1.0, 1)}, margin=0.0)
    with pytest.raises(SettingsError):
        time_scaling({"v": (np.nan, 1)})
    with pytest.raises(SettingsError):
        time_scaling({"v": (1.0, 4)})


def test_cartesian_ratios_of_a_circle_and_the_scaled_plan_peaks():
    r, f = 0.05, 3.0
    w = 2 * np.pi * f
    plan = circle_plan(radius=r, frequency_hz=f, turns=2.0, ease_s=0.0, rate_hz=2000.0)
    ratios = cartesian_ratios(plan.sample(RATE), PANDA)
    v_box, a_box, j_box = PANDA.per_axis
    # A circle's per-axis peaks are r w, r w^2 and r w^3.
    assert ratios["cartesian_velocity"][0] == pytest.approx(r * w / v_box, rel=1e-3)
    assert ratios["cartesian_acceleration"][0] == pytest.approx(r * w**2 / a_box, rel=1e-3)
    assert ratios["cartesian_jerk"][0] == pytest.approx(r * w**3 / j_box, rel=2e-2)
    ts = time_scaling(ratios, margin=0.9)
    assert ts.binding == "cartesian_acceleration"
    slowed = plan.sample(RATE, ts.factor)
    assert np.abs(slowed.acceleration).max() == pytest.approx(0.9 * a_box, rel=1e-3)
    assert np.abs(slowed.velocity).max() < v_box and np.abs(slowed.jerk).max() < j_box
    assert slowed.t[-1] == pytest.approx(ts.factor * plan.duration, abs=1e-3)


def test_cartesian_limits_validation():
    with pytest.raises(SettingsError, match="v_max"):
        CartesianLimits(0.0, 1.0, 1.0)
    with pytest.raises(SettingsError, match="j_max"):
        CartesianLimits(1.0, 1.0, np.inf)
    assert np.linalg.norm(np.full(3, PANDA.per_axis[0])) == pytest.approx(PANDA.v_max)


# -- online shaping --------------------------------------------------------------------------


def test_feasible_reference_is_reproduced_exactly_and_brought_to_rest():
    plan = circle_plan(frequency_hz=0.5, turns=1.0, ease_s=0.5)
    ref, shaper, pos, vel, acc = _run_shaper(plan, PANDA, extra=200, on_reference=True)
    n = ref.n_steps
    np.testing.assert_allclose(pos[:n], ref.position, atol=1e-12)
    np.testing.assert_allclose(vel[:n], ref.velocity, atol=1e-9)
    np.testing.assert_allclose(acc[:n], ref.acceleration, atol=1e-6)
    assert shaper.n_limited == 0 and shaper.n_junctions == 0
    assert shaper.at_rest
    np.testing.assert_allclose(pos[-1], ref.position[-1], atol=1e-12)
    np.testing.assert_allclose(vel[-1], 0.0, atol=1e-12)


def test_plan_starting_in_motion_is_joined_within_limits_then_followed():
    plan = circle_plan(frequency_hz=0.5, turns=1.0, ease_s=0.0)  # 0.157 m/s at t = 0
    ref, shaper, pos, vel, acc = _run_shaper(plan, PANDA)
    assert shaper.n_junctions == 1 and 0 < shaper.n_limited < 500
    joined = shaper.n_limited + 1
    np.testing.assert_allclose(pos[joined:], ref.position[joined:], atol=1e-9)
    # The junction keeps to the reduced acceleration it is allowed.
    frac = CartesianLimits(PANDA.v_max, 0.25 * PANDA.a_max, 0.25 * PANDA.j_max)
    _assert_within(frac, vel[:joined], acc[:joined], ref.dt)
    assert np.linalg.norm(pos - ref.position, axis=1).max() > 1e-4  # it did have to deviate


def test_infeasible_reference_is_shaped_within_limits():
    # 10 Hz circle executed unscaled: 16x the acceleration limit.
    limits = CartesianLimits(1.0, 5.0, 2000.0)
    plan = circle_plan(frequency_hz=10.0, turns=2.0, ease_s=0.05, rate_hz=1000.0)
    ref, shaper, pos, vel, acc = _run_shaper(plan, limits)
    assert shaper.n_limited > ref.n_steps // 2
    _assert_within(limits, vel, acc, ref.dt)


def test_advance_is_step_as_lists():
    """The loop's list interface gives the same states as step, junction and rest included."""
    plan = circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.05, rate_hz=RATE)
    ref = plan.sample(RATE)
    by_step, by_advance = CartesianShaper(ref, PANDA), CartesianShaper(ref, PANDA)
    for k in range(1, ref.n_steps + 200):
        s = by_step.step(k)
        position, velocity, acceleration, limited = by_advance.advance(k)
        assert all(type(x) is list for x in (position, velocity, acceleration))
        np.testing.assert_array_equal(s.position, position)
        np.testing.assert_array_equal(s.velocity, velocity)
        np.testing.assert_array_equal(s.acceleration, acceleration)
        assert s.limited == limited
    assert by_step.n_junctions == by_advance.n_junctions == 1
    assert by_step.n_limited == by_advance.n_limited > 0
    assert by_step.at_rest and by_advance.at_rest


def test_shaper_steps_in_order():
    ref = circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.2).sample(RATE)
    shaper = CartesianShaper(ref, PANDA)
    shaper.step(1)
    with pytest.raises(ShapingError, match="consecutive"):
        shaper.step(3)
    with pytest.raises(SettingsError):
        CartesianShaper(ref, PANDA, junction_fraction=0.0)


# -- joint-space estimate --------------------------------------------------------------------


def test_joint_ratios_closed_form():
    t = np.linspace(0.0, 2.0, 201)
    amp, w = np.array([0.3, 0.1, 0.0, 0.2, 0.0, 0.0, 0.05]), 2 * np.pi * 1.5
    q = amp * np.sin(w * t)[:, None]
    v_max, a_max, j_max = np.full(7, 2.0), np.full(7, 10.0), np.full(7, 5000.0)
    ratios = joint_ratios(JointPath(t, q, None), v_max, a_max, j_max)
    assert ratios["joint_velocity"][0] == pytest.approx(0.3 * w / 2.0, rel=1e-3)
    assert ratios["joint_acceleration"][0] == pytest.approx(0.3 * w**2 / 10.0, rel=1e-3)
    assert ratios["joint_jerk"][0] == pytest.approx(0.3 * w**3 / 5000.0, rel=1e-2)
    assert joint_ratios(JointPath(t[:3], q[:3], None), v_max, a_max, j_max) == {}


def test_resolve_joint_path_follows_the_plan_and_reports_where_it_fails(robot):
    plan = circle_plan(frequency_hz=1.0, turns=1.0, ease_s=0.3)
    q0 = robot.ik(plan.position[0])
    hold = robot.fk(q0)[1]
    path = resolve_joint_path(PlanCurve(plan), robot, q0, hold)
    assert path.unreachable_at is None
    expected = CubicSpline(plan.t, plan.position)(path.t)
    for q, p in zip(path.q[::10], expected[::10], strict=True):
        pos, rot = robot.fk(q)
        np.testing.assert_allclose(pos, p, atol=1e-6)
        np.testing.assert_allclose(rot, hold, atol=1e-6)
    # Warm starting stays on one branch: neighbouring samples are close in joint space.
    assert np.abs(np.diff(path.q, axis=0)).max() < 0.05
    far = Plan([0.0, 1.0], [plan.position[0], plan.position[0] + [2.0, 0.0, 0.0]])
    cut = resolve_joint_path(PlanCurve(far), robot, q0, hold)
    assert cut.unreachable_at is not None and 0.0 < cut.unreachable_at < 1.0
    assert cut.q.shape[0] == cut.t.size


def test_binding_limits_without_time_scaling_are_shaped_not_refused():
    """A plan faster than the limits, time scaling off: ruckig lags it instead of failing."""
    from executor.execution import execute
    from executor.plan import circle_plan
    from executor.settings import ExecutorSettings

    plan = circle_plan(frequency_hz=1.0, turns=0.5, ease_s=0.2)
    res = execute(plan, ExecutorSettings(time_scaling=False, cartesian_v_max=0.1,
                                         plots=False))
    assert res.status != "shaping_error", res.summary.get("message")
    # The shaped reference lagged the plan: the run is not ok, and says why.
    assert res.status == "deviated"
    assert any("shaping limited" in c for c in res.summary["deviation"]["causes"])
    speed = np.linalg.norm(res.log["shaped_vel"], axis=1)
    assert speed.max() <= 0.1 * (1 + 1e-6)
    assert res.summary["shaper_limited_ticks"] > 0


def test_holdable_targets_respect_the_velocity_reachable_under_jerk():
    from executor.shaping import holdable_targets

    rng = np.random.default_rng(0)
    v = rng.uniform(-0.2, 0.2, (500, 3))
    a = rng.uniform(-3.0, 3.0, (500, 3))
    vb, ab, jb = 0.1, 2.0, 20.0
    vc, ac = holdable_targets(v, a, vb, ab, jb)
    assert np.all(np.abs(vc) <= vb) and np.all(np.abs(ac) <= ab)
    # Velocity change while the acceleration ramps to or from zero at the jerk limit.
    assert np.all(np.abs(vc) + ac**2 / (2 * jb) <= vb * (1 + 1e-9))
    # Targets already holdable are untouched.
    inside = (np.abs(v) <= vb) & (np.abs(a) <= ab) & (
        np.abs(v) + a**2 / (2 * jb) <= vb * (1 - 1e-6))
    np.testing.assert_array_equal(ac[inside], a[inside])
