"""Fit a scenario's writhe ProMP: its demonstrations, its model defaults, one seed."""

from __future__ import annotations

import numpy as np

from model import WritheProMP
from scenarios.demos.container import Demos
from scenarios.tasks.registry import Scenario


def fit_scenario_model(
    scenario: Scenario, rng: np.random.Generator, n_demos: int | None = None,
    with_context: bool = True,
) -> tuple[WritheProMP, Demos]:
    """Fit a :class:`~model.WritheProMP` with the scenario's defaults to its demonstrations.

    ``with_context=False`` ignores the demos' contexts (a context-free model, as in the
    paper's REPS experiment). Returns the fitted model and the
    :class:`~scenarios.demos.Demos` it was fitted to.
    """
    demos = scenario.demos(n_demos, rng)
    seed = int(rng.integers(2**31 - 1))  # an int: the settings are written to JSON
    model = WritheProMP(**scenario.model_defaults, random_state=seed).fit(
        list(demos.positions), demos.contexts if with_context else None,
        times=list(demos.times),
    )
    return model, demos
