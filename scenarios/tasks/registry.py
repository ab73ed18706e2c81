"""Scenarios by name: ``get_scenario("feeding")`` and the :class:`Scenario` interface they share.

Registered: "feeding", "table-touch", "shaking" (synthetic, seeded) and "handwriting" (LASA, real
human demonstrations). Settings of a scenario are overridden by keyword, e.g.
``get_scenario("handwriting", shape="Sshape")`` or ``get_scenario("shaking",
centre_as_context=False)`` (shaking without its context). Own demonstrations are read with
:func:`scenarios.load_demos`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Protocol, runtime_checkable

import numpy as np

from scenarios.demos.container import Demos
from scenarios.errors import ScenarioInputError
from scenarios.tasks.contexts import ContextSpec
from scenarios.tasks.feeding import FEEDING
from scenarios.tasks.handwriting import HandwritingScenario
from scenarios.tasks.shaking import SHAKING
from scenarios.tasks.table_touch import TABLE_TOUCH


@runtime_checkable
class Scenario(Protocol):
    """What every scenario offers (all are frozen dataclasses).

    Attributes
    ----------
    name, description : str
    model_defaults : dict
        Model settings that suit the task, e.g. ``{"n_basis": 20, "n_chunks": 8}``
        (:func:`scenarios.pipeline.fit.model_params` turns them into ``WritheProMP``
        parameters).
    duration : float
        s, typical duration of a demonstration.
    """

    name: str
    description: str
    model_defaults: dict
    duration: float

    def demos(self, n_demos: int | None = None, rng: np.random.Generator | None = None) -> Demos:
        """A demonstration set (None: the scenario's default size / default seed)."""
        ...

    def context_spec(self) -> ContextSpec | None:
        """The context's components (name, unit, valid range), or None without context."""
        ...

    def sample_context(self, rng: np.random.Generator) -> np.ndarray | None:
        """A random valid context ``(d_s,)``, or None without context."""
        ...

    def context_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(low, high)``, each ``(d_s,)``, or None without context."""
        ...

    def scene(self, context: np.ndarray | None = None) -> list[dict]:
        """Boxes ``{"name", "shape": "box", "half_extents", "position", "rgba"}`` (m)."""
        ...


SCENARIOS: Mapping[str, Scenario] = MappingProxyType(
    {s.name: s for s in (FEEDING, TABLE_TOUCH, SHAKING, HandwritingScenario())}
)


def scenario_names() -> tuple[str, ...]:
    """Names of the registered scenarios."""
    return tuple(SCENARIOS)


def get_scenario(name: str, **settings: object) -> Scenario:
    """The scenario registered as ``name``, with ``settings`` overriding its fields.

    Raises
    ------
    ScenarioInputError
        On an unknown name or setting.
    """
    if name not in SCENARIOS:
        raise ScenarioInputError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")
    scenario = SCENARIOS[name]
    if not settings:
        return scenario
    known = {f.name for f in dataclasses.fields(scenario)}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise ScenarioInputError(
            f"scenario {name!r} has no setting(s) {unknown}; known: {', '.join(sorted(known))}"
        )
    return dataclasses.replace(scenario, **settings)
