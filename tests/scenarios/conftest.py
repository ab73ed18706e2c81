"""Fixtures of the scenarios tests: every task's demonstration set, drawn once per test run.

``sets``: each registered task's demonstrations (seed 11); ``clean_sets``: the same motions
without sensor noise (handwriting: the data as they are). Both are read-only :class:`Demos`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from scenarios.demos.container import Demos
from scenarios.tasks.registry import SCENARIOS
from tests.scenarios.demo_tools import n_demos_of


@pytest.fixture(scope="session")
def sets() -> dict[str, Demos]:
    return {
        name: get.demos(n_demos_of(name), np.random.default_rng(11))
        for name, get in SCENARIOS.items()
    }


@pytest.fixture(scope="session")
def clean_sets() -> dict[str, Demos]:
    out = {}
    for name, scenario in SCENARIOS.items():
        if name != "handwriting":
            scenario = dataclasses.replace(scenario, noise_std=0.0)
        out[name] = scenario.demos(n_demos_of(name), np.random.default_rng(11))
    return out
