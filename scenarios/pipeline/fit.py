"""Fit a scenario's writhe ProMP: its demonstrations, its model defaults, one seed."""

from __future__ import annotations

import numpy as np

from model import WritheProMP
from scenarios.demos.container import Demos
from scenarios.tasks.registry import Scenario

#: Scenario model defaults -> WritheProMP parameters.
_MODEL_KEYS = {"n_basis": "n_basis", "n_sub": "n_chunks"}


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
    params = {_MODEL_KEYS[k]: v for k, v in scenario.model_defaults.items() if k in _MODEL_KEYS}
    model = WritheProMP(**params).fit(
        list(demos.positions), demos.contexts if with_context else None,
        times=list(demos.times), rng=rng,
    )
    return model, demos
