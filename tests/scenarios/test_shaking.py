"""The shaking task: curls that change plane about a centre that is its context (by default)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from scenarios.errors import ScenarioInputError
from scenarios.tasks.registry import get_scenario
from scenarios.tasks.shaking import ShakingScenario
from tests.scenarios.demo_tools import finite_differences


def test_shaking_centre_context_explains_where_the_curls_are():
    scenario = get_scenario("shaking")  # the centre is the default context
    assert scenario == ShakingScenario(centre_as_context=True)
    demos = scenario.demos(15, np.random.default_rng(8))
    assert demos.context_names == ("centre_x", "centre_y", "centre_z")
    middles = np.array([y[len(y) // 3 : 2 * len(y) // 3].mean(axis=0) for y in demos.positions])
    errors = np.linalg.norm(middles - demos.contexts, axis=1)
    assert errors.max() < 0.03
    other = np.linalg.norm(middles[:, None] - demos.contexts[None], axis=2)
    assert (np.argmin(other, axis=1) == np.arange(demos.n_demos)).mean() > 0.8
    with pytest.raises(ScenarioInputError):
        ShakingScenario(n_cycles=0)


def test_shaking_curls_change_plane():
    (y,) = dataclasses.replace(get_scenario("shaking"), noise_std=0.0).demos(1).positions
    v, a = finite_differences(np.arange(len(y)) / 40.0, y)
    binormal = np.cross(v, a)
    moving = np.linalg.norm(binormal, axis=1) > 0.2 * np.linalg.norm(binormal, axis=1).max()
    unit = binormal[moving] / np.linalg.norm(binormal[moving], axis=1, keepdims=True)
    # A planar curve keeps +-one binormal; the loop normals here spread over a cone.
    spread = np.linalg.svd(unit - unit.mean(axis=0), compute_uv=False)
    assert spread[1] > 0.1 * spread[0]


def test_without_context_the_centre_wanders_unexplained():
    """``centre_as_context=False``: no context, and the middles of the demonstrations spread by
    the +-2 cm the centre varies (uniform: SD 2 / sqrt(3) = 1.15 cm per axis), against a box of
    centres 6-24 cm wide with context."""
    variant = ShakingScenario(centre_as_context=False)
    assert variant.context_spec() is None and variant.sample_context(None) is None
    demos = variant.demos(40, np.random.default_rng(3))
    assert demos.contexts is None and demos.context_names == ()
    middles = np.array([y[len(y) // 3 : 2 * len(y) // 3].mean(axis=0) for y in demos.positions])
    spread = middles.std(axis=0)
    assert np.all(spread < 0.02) and np.all(spread > 0.005), spread
    with_context = get_scenario("shaking").demos(40, np.random.default_rng(3))
    assert np.all(np.ptp(with_context.contexts, axis=0) > 0.04)
