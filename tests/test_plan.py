"""Plans: validation, CSV/NPZ round trips, malformed files, resampling against closed forms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from executor.errors import PlanError
from executor.plan import Plan, circle_plan, load_plan

ROOT = Path(__file__).resolve().parents[1]


def _oriented_plan(n: int = 12) -> Plan:
    t = np.linspace(0.0, 1.1, n) ** 1.2  # uneven spacing on purpose
    position = np.column_stack([0.4 + 0.1 * t, 0.05 * np.sin(3 * t), 0.5 - 0.02 * t**2])
    quat = Rotation.from_euler("xyz", np.column_stack([np.pi + 0.2 * t, 0.1 * t, t**2])).as_quat()
    return Plan(t, position, quat)


# -- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("t", "position", "match"),
    [
        ([0.0, 1.0, np.nan], np.zeros((3, 3)), "t row 2"),
        ([0.0, 1.0, 2.0], [[0, 0, 0], [0, np.nan, 0], [0, 0, 0]], "position row 1"),
        ([0.0, 1.0, 2.0], [[0, 0, 0], [0, np.inf, 0], [0, 0, 0]], "NaN and infinity"),
        ([0.0, 1.0, 1.0], np.zeros((3, 3)), r"strictly increasing.*t\[2\]"),
        ([0.0, 2.0, 1.0], np.zeros((3, 3)), "strictly increasing"),
        ([0.0, 1.0, 2.0], np.zeros((3, 2)), r"shape \(3, 3\)"),
        ([0.0, 1.0], np.zeros((3, 3)), r"shape \(2, 3\)"),
        ([0.0], np.zeros((1, 3)), "at least 2"),
        ([[0.0, 1.0]], np.zeros((2, 3)), "1-D"),
        (["a", "b"], np.zeros((2, 3)), "numeric"),
    ],
)
def test_malformed_arrays_raise_plan_error(t, position, match):
    with pytest.raises(PlanError, match=match):
        Plan(t, position)


def test_orientation_validation():
    t, p = [0.0, 1.0], np.zeros((2, 3))
    with pytest.raises(PlanError, match="shape"):
        Plan(t, p, np.zeros((2, 3)))
    with pytest.raises(PlanError, match="unit norm"):
        Plan(t, p, [[0, 0, 0, 1], [0, 0, 0, 2]])
    with pytest.raises(PlanError, match="orientation row 1"):
        Plan(t, p, [[0, 0, 0, 1], [0, np.nan, 0, 1]])
    # Rounding-level deviations from unit norm are normalized away.
    plan = Plan(t, p, [[0, 0, 0, 1 + 1e-6], [0, 0, 0, 1]])
    assert np.allclose(np.linalg.norm(plan.orientation, axis=1), 1.0, atol=1e-15)


def test_plan_arrays_are_copied_and_read_only():
    t = np.array([0.0, 1.0])
    plan = Plan(t, np.zeros((2, 3)))
    t[1] = 5.0
    assert plan.t[1] == 1.0
    with pytest.raises(ValueError):
        plan.position[0, 0] = 1.0


# -- files -----------------------------------------------------------------------------------


@pytest.mark.parametrize("oriented", [False, True])
@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_file_round_trip_is_exact(tmp_path, suffix, oriented):
    plan = _oriented_plan()
    if not oriented:
        plan = Plan(plan.t, plan.position)
    path = tmp_path / f"plan{suffix}"
    (plan.to_csv if suffix == ".csv" else plan.to_npz)(path)
    back = load_plan(path)
    np.testing.assert_array_equal(back.t, plan.t)
    np.testing.assert_array_equal(back.position, plan.position)
    if oriented:
        np.testing.assert_array_equal(back.orientation, plan.orientation)
    else:
        assert back.orientation is None
    assert back.source == str(path)


@st.composite
def plans(draw) -> Plan:
    """Any valid plan: 2-30 strictly increasing times, finite positions, optionally unit
    quaternions (drawn, so that a failure shrinks to the smallest plan that shows it)."""
    n = draw(st.integers(2, 30))
    steps = draw(hnp.arrays(float, n - 1, elements=st.floats(1e-3, 10.0)))
    t0 = draw(st.floats(-100.0, 100.0))
    t = t0 + np.concatenate([[0.0], np.cumsum(steps)])
    if np.any(np.diff(t) <= 0):  # absorbed by rounding at a large t0
        t = t0 + np.arange(n, dtype=float)
    position = draw(hnp.arrays(float, (n, 3), elements=st.floats(-5.0, 5.0)))
    orientation = None
    if draw(st.booleans()):
        raw = draw(hnp.arrays(float, (n, 4), elements=st.floats(-1.0, 1.0)))
        raw[np.linalg.norm(raw, axis=1) < 1e-3] = [0.0, 0.0, 0.0, 1.0]
        orientation = raw / np.linalg.norm(raw, axis=1, keepdims=True)
    return Plan(t, position, orientation)


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(plan=plans(), suffix=st.sampled_from([".csv", ".npz"]))
def test_any_plan_round_trips_exactly(tmp_path, plan, suffix):
    path = tmp_path / f"plan{suffix}"
    (plan.to_csv if suffix == ".csv" else plan.to_npz)(path)
    back = load_plan(path)
    np.testing.assert_array_equal(back.t, plan.t)
    np.testing.assert_array_equal(back.position, plan.position)
    if plan.orientation is None:
        assert back.orientation is None
    else:
        # Re-normalized on loading: equal to the last bit or within one rounding.
        np.testing.assert_allclose(back.orientation, plan.orientation, rtol=0, atol=4e-16)


def test_csv_header_and_column_order(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("z, t, y, x\n0.3, 0.0, 0.2, 0.1\n0.3, 0.5, 0.2, 0.2\n")
    plan = load_plan(path)
    np.testing.assert_array_equal(plan.t, [0.0, 0.5])
    np.testing.assert_array_equal(plan.position, [[0.1, 0.2, 0.3], [0.2, 0.2, 0.3]])
    _oriented_plan().to_csv(path)
    assert path.read_text().splitlines()[0] == "t,x,y,z,qx,qy,qz,qw"


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("t,x,y,z\n0,0,0,0\n1,0,nan,0\n", "position row 1"),
        ("t,x,y,z\n0,0,0,0\n1,0,,0\n", "position row 1"),
        ("t,x,y,z\n0,0,0,0\n0,1,0,0\n", "strictly increasing"),
        ("t,x,y\n0,0,0\n1,0,0\n", r"missing \['z'\]"),
        ("t,x,y,z,w\n0,0,0,0,0\n1,0,0,0,0\n", r"unexpected \['w'\]"),
        ("t,x,y,z,qx\n0,0,0,0,0\n1,0,0,0,0\n", r"missing \['qw', 'qy', 'qz'\]"),
        ("t,x,y,z\n0,0,0,0\n1,0,abc,0\n", "row 2 column 'y' is not a number"),
        ("t,x,y,z\n0,0,0,0\n", "at least 2"),
        ("", "not a readable CSV"),
    ],
)
def test_malformed_csv_names_file_and_problem(tmp_path, content, match):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(PlanError, match=match) as info:
        load_plan(path)
    assert str(path) in str(info.value)


def test_malformed_npz_and_other_files(tmp_path):
    path = tmp_path / "bad.npz"
    np.savez(path, t=np.arange(3.0))
    with pytest.raises(PlanError, match=r"missing \['position'\]"):
        load_plan(path)
    np.savez(path, t=np.arange(3.0), position=np.zeros((3, 3)), extra=np.zeros(2))
    with pytest.raises(PlanError, match=r"unexpected \['extra'\]"):
        load_plan(path)
    np.savez(path, t=np.array([0.0, 1.0, np.nan]), position=np.zeros((3, 3)))
    with pytest.raises(PlanError, match="t row 2"):
        load_plan(path)
    path.write_bytes(b"not a zip archive")
    with pytest.raises(PlanError, match="not a readable NPZ"):
        load_plan(path)
    with pytest.raises(PlanError, match="no such plan file"):
        load_plan(tmp_path / "missing.csv")
    (tmp_path / "plan.txt").write_text("t,x,y,z\n")
    with pytest.raises(PlanError, match="unknown plan format"):
        load_plan(tmp_path / "plan.txt")


# -- resampling --------------------------------------------------------------------------------


def test_sample_reproduces_a_cubic_and_its_derivatives():
    """A not-a-knot spline is exact for a cubic; compare with the polynomial's derivatives."""
    coeffs = np.array([[0.3, -0.2, 0.1], [0.5, 0.4, -0.3], [-0.7, 0.2, 0.05], [0.2, 0.1, 0.4]])
    poly = [np.polynomial.Polynomial(coeffs[:, a]) for a in range(3)]
    t = np.array([0.0, 0.13, 0.4, 0.55, 0.9, 1.2])
    plan = Plan(t, np.column_stack([p(t) for p in poly]))
    for scale in (1.0, 2.5):
        ref = plan.sample(200.0, scale)
        assert ref.dt == pytest.approx(0.005)
        assert ref.t[-1] == pytest.approx(scale * 1.2, abs=ref.dt)
        tau = np.minimum(ref.t, scale * 1.2) / scale
        for order, got in enumerate((ref.position, ref.velocity, ref.acceleration, ref.jerk)):
            want = np.column_stack([p.deriv(order)(tau) if order else p(tau) for p in poly])
            np.testing.assert_allclose(got, want / scale**order, atol=1e-12)
    np.testing.assert_allclose(plan.sample(200.0).position[-1], plan.position[-1], atol=1e-15)


def test_sample_orientation_and_world_angular_velocity():
    plan = _oriented_plan()
    ref = plan.sample(1000.0, 1.5)
    # The interpolant passes through the plan's orientations at the knots (time-scaled).
    knots = np.rint(1.5 * (plan.t - plan.t[0]) / ref.dt).astype(int)
    on_grid = np.abs(knots * ref.dt - 1.5 * (plan.t - plan.t[0])) < 1e-9
    got = Rotation.from_quat(ref.orientation[knots[on_grid]])
    want = Rotation.from_quat(plan.orientation[on_grid])
    assert np.all((got * want.inv()).magnitude() < 1e-9)
    # Base-frame angular velocity against central differences of the rotations (the last grid
    # step is shorter: it ends on the plan's last point).
    rot = Rotation.from_quat(ref.orientation[:-1])
    fd = (rot[2:] * rot[:-2].inv()).as_rotvec() / (2 * ref.dt)
    np.testing.assert_allclose(ref.angular_velocity[1:-2], fd, atol=2e-3)
    assert np.abs(ref.angular_velocity).max() > 0.5  # the check is not vacuous


def test_sample_rejects_bad_rate_and_scale():
    plan = Plan([0.0, 1.0], np.zeros((2, 3)))
    with pytest.raises(PlanError, match="rate_hz"):
        plan.sample(0.0)
    with pytest.raises(PlanError, match="time_scale"):
        plan.sample(100.0, 0.5)


# -- the example circle --------------------------------------------------------------------------


def test_circle_plan_geometry_and_rest_at_both_ends():
    plan = circle_plan(center=(0.45, 0.0, 0.45), radius=0.05, frequency_hz=0.25, turns=2.0,
                       ease_s=1.0)
    assert plan.duration == pytest.approx(9.0)
    offsets = plan.position - [0.45, 0.0, 0.45]
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), 0.05, atol=1e-15)
    np.testing.assert_allclose(offsets[:, 0], 0.0)
    ref = plan.sample(1000.0)
    speed = np.linalg.norm(ref.velocity, axis=1)
    # Full speed 2 pi f r between the ramps; at rest at both ends.
    middle = (ref.t > 1.2) & (ref.t < 7.8)
    np.testing.assert_allclose(speed[middle], 2 * np.pi * 0.25 * 0.05, rtol=1e-4)
    assert speed[0] < 1e-5 and speed[-1] < 1e-5
    # Two full turns: the unwrapped phase advances by 4 pi.
    phase = np.unwrap(np.arctan2(offsets[:, 2], offsets[:, 1]))
    assert phase[-1] - phase[0] == pytest.approx(4 * np.pi, abs=1e-9)
    with pytest.raises(PlanError, match="ease_s"):
        circle_plan(frequency_hz=4.0, turns=1.0, ease_s=1.0)


def test_shipped_circle_csv_is_the_documented_circle():
    path = ROOT / "plans" / "circle.csv"
    assert path.read_text().splitlines()[0] == "t,x,y,z"
    shipped, generated = load_plan(path), circle_plan()
    np.testing.assert_allclose(shipped.t, generated.t, atol=1e-15)
    np.testing.assert_allclose(shipped.position, generated.position, atol=1e-15)
    extent = shipped.position.max(axis=0) - shipped.position.min(axis=0)
    np.testing.assert_allclose(extent, [0.0, 0.1, 0.1], atol=1e-6)  # 10 cm across
