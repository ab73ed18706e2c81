"""Fit a task's writhe ProMP: its demonstrations, its model defaults, one seed.

:func:`fit_demos` is the one place a :class:`~model.WritheProMP` is constructed and fitted for
the pipeline and the experiments, so a change of the model's constructor or ``fit`` signature is
made here.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from model import WritheProMP
from scenarios.demos.container import Demos
from scenarios.errors import ScenarioInputError
from scenarios.tasks.registry import Scenario

#: Task model defaults and user overrides -> WritheProMP parameters.
_MODEL_KEYS = {"n_basis": "n_basis", "n_chunks": "n_chunks"}


def model_params(scenario: Scenario, overrides: Mapping[str, object] | None = None) -> dict:
    """The :class:`~model.WritheProMP` parameters of ``scenario``, with ``overrides`` on top.

    Parameters
    ----------
    scenario : Scenario
        Its ``model_defaults`` (``n_basis``, ``n_chunks``) are translated.
    overrides : mapping, optional
        ``{"n_basis": ..., "n_chunks": ...}``; None values are ignored.

    Raises
    ------
    ScenarioInputError
        On an override that is not a model setting.
    """
    params = {_MODEL_KEYS[k]: v for k, v in scenario.model_defaults.items() if k in _MODEL_KEYS}
    for key, value in (overrides or {}).items():
        if key not in _MODEL_KEYS:
            raise ScenarioInputError(
                f"unknown model setting {key!r}; known: {', '.join(sorted(set(_MODEL_KEYS)))}"
            )
        if value is not None:
            params[_MODEL_KEYS[key]] = value
    return params


def fit_demos(demos: Demos, params: Mapping[str, object], rng: np.random.Generator,
              with_context: bool = True) -> WritheProMP:
    """A :class:`~model.WritheProMP` of ``params`` fitted to ``demos``, its seed drawn from ``rng``.

    ``with_context=False`` ignores the demos' contexts (a context-free model, as in the paper's
    REPS experiment).
    """
    seed = int(rng.integers(2**31 - 1))  # an int: the model's settings are written to JSON
    return WritheProMP(**params, random_state=seed).fit(
        list(demos.positions), demos.contexts if with_context else None,
        times=list(demos.times),
    )


def fit_scenario_model(
    scenario: Scenario, rng: np.random.Generator, n_demos: int | None = None,
    with_context: bool = True,
) -> tuple[WritheProMP, Demos]:
    """Fit a :class:`~model.WritheProMP` with the scenario's defaults to its demonstrations.

    The demonstrations are drawn with ``rng``, then the model is fitted with it. Returns the
    fitted model and the :class:`~scenarios.demos.Demos` it was fitted to.
    """
    demos = scenario.demos(n_demos, rng)
    return fit_demos(demos, model_params(scenario), rng, with_context), demos
