"""What every task's demonstration set offers: a robot's recording inside the workspace,
seeded, with contexts inside their bounds, model defaults that resolve it and a scene.
"""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.tasks.handwriting import LASA_SOURCE
from scenarios.tasks.registry import SCENARIOS, get_scenario
from scenarios.tasks.strokes import SYNTHETIC_SOURCE
from tests.scenarios.demo_tools import (
    SYNTHETIC,
    assert_same_demos,
    finite_differences,
    first_demos,
    n_demos_of,
)

WORKSPACE_LOW = np.array([0.3, -0.35, 0.1])
WORKSPACE_HIGH = np.array([0.65, 0.35, 0.7])


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_demos_are_finite_inside_the_workspace_and_recorded_like_a_robot(name, sets):
    demos = sets[name]
    assert demos.n_demos == n_demos_of(name) and demos.dim == 3
    lengths = []
    for t, y in zip(demos.times, demos.positions, strict=True):
        assert np.isfinite(y).all() and t[0] == 0.0
        assert (y >= WORKSPACE_LOW).all() and (y <= WORKSPACE_HIGH).all()
        assert 100 <= t.shape[0] <= 300 and 3.0 <= t[-1] <= 8.0
        assert 30.0 <= 1.0 / np.median(np.diff(t)) <= 100.0
        lengths.append(t.shape[0])
    assert len(set(lengths)) > 1 and np.ptp(demos.durations) > 0.2
    expected = LASA_SOURCE if name == "handwriting" else SYNTHETIC_SOURCE
    assert demos.source == expected


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_speeds_and_accelerations_stay_within_the_teaching_bounds(name, sets, clean_sets):
    for t, y in zip(clean_sets[name].times, clean_sets[name].positions, strict=True):
        v, a = finite_differences(t, y)
        assert np.linalg.norm(v, axis=1).max() <= 0.5
        assert np.linalg.norm(a, axis=1).max() <= 6.5  # moderate against the 13 m/s^2 limit
        if name != "handwriting":  # LASA writers may still move in their last sample
            assert np.linalg.norm(v[[0, -1]], axis=1).max() < 0.02
    for t, y in zip(sets[name].times, sets[name].positions, strict=True):
        speed = np.linalg.norm(finite_differences(t, y)[0], axis=1)
        assert speed.max() <= 0.6  # noise adds a few cm/s


@pytest.mark.parametrize("name", SYNTHETIC)
def test_sensor_noise_is_half_a_millimetre(name, sets, clean_sets):
    residual = np.concatenate(
        [
            (a - b).ravel()
            for a, b in zip(sets[name].positions, clean_sets[name].positions, strict=True)
        ]
    )
    assert residual.std() == pytest.approx(5e-4, rel=0.05)


@pytest.mark.parametrize("name", SYNTHETIC)
def test_same_seed_same_demos_other_seed_other_demos(name):
    scenario = get_scenario(name)
    first = scenario.demos(8, np.random.default_rng(5))
    assert_same_demos(first, scenario.demos(8, np.random.default_rng(5)))
    assert_same_demos(scenario.demos(), scenario.demos())  # the default seed is fixed
    other = scenario.demos(8, np.random.default_rng(6))
    assert not np.allclose(first.positions[0][:50], other.positions[0][:50], atol=1e-2)
    # Demo k does not depend on how many are drawn.
    assert_same_demos(scenario.demos(3, np.random.default_rng(5)), first_demos(first, 3))
    # One generator used twice gives two different sets.
    rng = np.random.default_rng(5)
    again = scenario.demos(8, rng), scenario.demos(8, rng)
    assert not np.array_equal(again[0].positions[0][:50], again[1].positions[0][:50])


@pytest.mark.parametrize(
    ("name", "count"), [("feeding", 6), ("table-touch", 6), ("shaking", 3), ("handwriting", 0)]
)
def test_contexts_match_counts_and_bounds(name, count, sets):
    scenario, demos = get_scenario(name), sets[name]
    assert demos.n_context == count and len(demos.context_names) == count
    if count == 0:
        assert demos.contexts is None and scenario.context_bounds() is None
        assert scenario.sample_context(np.random.default_rng(0)) is None
        return
    low, high = scenario.context_bounds()
    assert demos.contexts.shape == (demos.n_demos, count) and (low < high).all()
    assert ((demos.contexts >= low) & (demos.contexts <= high)).all()
    drawn = np.array([scenario.sample_context(np.random.default_rng(i)) for i in range(20)])
    assert ((drawn >= low) & (drawn <= high)).all() and np.ptp(drawn, axis=0).min() > 0


def _nearest_own(paths: list[np.ndarray], points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest approach of every path to every point: ``(n_demos, n_demos)`` m, and own ones."""
    d = np.array([[np.linalg.norm(y - q, axis=1).min() for q in points] for y in paths])
    return d, np.diag(d)


@pytest.mark.parametrize(("name", "first_radius"), [("feeding", 0.01), ("table-touch", 0.005)])
def test_demos_pass_their_own_context_points(name, first_radius, clean_sets):
    demos = clean_sets[name]
    for points, radius in ((demos.contexts[:, :3], first_radius), (demos.contexts[:, 3:], 1e-6)):
        d, own = _nearest_own(demos.positions, points)
        assert own.max() < radius
        # Each demonstration is closer to its own context than to any other demo's.
        assert (np.argmin(d, axis=1) == np.arange(demos.n_demos)).all()
    ends = np.array([y[-1] for y in demos.positions])
    np.testing.assert_allclose(ends, demos.contexts[:, 3:], atol=1e-9)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_model_defaults_resolve_the_demos(name, clean_sets):
    """Normalized Gaussian RBFs (spacing = width) with ``n_basis`` fit each clean demo to < 5 mm."""
    n_basis = get_scenario(name).model_defaults["n_basis"]
    centres = np.linspace(0.0, 1.0, n_basis)
    for t, y in zip(clean_sets[name].times, clean_sets[name].positions, strict=True):
        phi = np.exp(-0.5 * ((t[:, None] / t[-1] - centres) * (n_basis - 1)) ** 2)
        phi /= phi.sum(axis=1, keepdims=True)
        weights = np.linalg.lstsq(phi, y, rcond=None)[0]
        assert np.linalg.norm(phi @ weights - y, axis=1).max() < 5e-3


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scene_objects_are_well_formed(name, sets):
    scenario = get_scenario(name)
    context = None if sets[name].contexts is None else sets[name].contexts[0]
    for ctx in (None, context):
        objects = scenario.scene(ctx)
        assert objects and len({o["name"] for o in objects}) == len(objects)
        for obj in objects:
            assert obj["shape"] == "box"
            assert len(obj["half_extents"]) == 3 and min(obj["half_extents"]) > 0
            assert len(obj["position"]) == 3 and len(obj["rgba"]) == 4
            assert all(isinstance(v, float) for v in (*obj["position"], *obj["rgba"]))


def test_scene_surfaces_are_where_the_demos_touch(sets):
    feed = sets["feeding"].contexts[0]
    boxes = {o["name"]: o for o in get_scenario("feeding").scene(feed)}
    plate = boxes["plate"]
    assert plate["position"][2] + plate["half_extents"][2] == pytest.approx(feed[2])
    touch = sets["table-touch"].contexts[0]
    table = {o["name"]: o for o in get_scenario("table-touch").scene(touch)}["table"]
    assert table["position"][2] + table["half_extents"][2] == pytest.approx(touch[2])
    board = get_scenario("handwriting").scene()[0]
    assert board["position"][0] - board["half_extents"][0] == pytest.approx(0.5)
