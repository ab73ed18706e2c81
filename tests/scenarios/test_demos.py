"""The Demos container and the small functions the tasks share (scenarios/demos/container.py)."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.demos.container import Demos, as_generator, check_n_demos
from scenarios.errors import DemoFileError, ScenarioError, ScenarioInputError
from scenarios.tasks.registry import get_scenario


def test_demos_validates_its_input_and_is_read_only():
    t, y = np.linspace(0, 1, 5), np.zeros((5, 3))
    demos = Demos([t], [y], np.ones((1, 2)), ("a", "b"), "test")
    with pytest.raises(ValueError, match="read-only"):
        demos.positions[0][0, 0] = 1.0
    bad = [
        ([t], [y, y]),
        ([t], [np.zeros((4, 3))]),
        ([t + 1], [y]),
        ([t[::-1] - 1], [y]),
        ([t], [np.full((5, 3), np.nan)]),
        ([t, t], [y, np.zeros((5, 2))]),
        ([], []),
    ]
    for times, positions in bad:
        with pytest.raises(ScenarioInputError):
            Demos(times, positions)
    for contexts, names in (
        (np.ones((2, 2)), ("a", "b")),
        (np.ones((1, 2)), ("a",)),
        (None, ("a",)),
    ):
        with pytest.raises(ScenarioInputError):
            Demos([t], [y], contexts, names)
    with pytest.raises(ScenarioInputError):
        Demos([t], [y], np.ones((1, 2)), ("a", "a"))
    with pytest.raises(ScenarioInputError):
        Demos([t], [y], source="two\nlines")
    assert issubclass(DemoFileError, ScenarioError) and issubclass(DemoFileError, ValueError)


def test_rng_and_count_arguments_reject_bad_values():
    assert isinstance(as_generator(None), np.random.Generator)
    assert as_generator(3).integers(1000) == np.random.default_rng(3).integers(1000)
    for bad in ("seed", 1.5, True):
        with pytest.raises(ScenarioInputError):
            as_generator(bad)
    assert check_n_demos(None, 9) == 9
    for bad in (0, -2, 2.0, True):
        with pytest.raises(ScenarioInputError):
            check_n_demos(bad, 9)
    with pytest.raises(ScenarioInputError):
        get_scenario("feeding").demos(0)
    with pytest.raises(ScenarioInputError, match="rate"):
        get_scenario("table-touch", rate=0.0).demos(2)
