"""The scenario registry: names, the Scenario interface, settings by keyword."""

from __future__ import annotations

import pytest

from scenarios.errors import ScenarioInputError
from scenarios.tasks.registry import Scenario, get_scenario, scenario_names


def test_registry_names_and_interface():
    assert scenario_names() == ("feeding", "table-touch", "shaking", "handwriting")
    for name in scenario_names():
        scenario = get_scenario(name)
        assert isinstance(scenario, Scenario) and scenario.name == name
        assert scenario.description and 3.0 <= scenario.duration <= 8.0
        defaults = scenario.model_defaults
        assert defaults["n_chunks"] >= 4 and defaults["n_basis"] >= 10
    assert get_scenario("handwriting", shape="Sshape").shape == "Sshape"
    assert get_scenario("shaking").context_bounds() is not None  # its centre, by default
    assert get_scenario("shaking", centre_as_context=False).context_bounds() is None
    with pytest.raises(ScenarioInputError, match="feeding"):
        get_scenario("cooking")
    with pytest.raises(ScenarioInputError, match="no setting"):
        get_scenario("feeding", colour="red")
