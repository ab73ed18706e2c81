"""Scenarios: demonstration sets for the paper's tasks and the experiments users run on them.

What to import for what:

- a task's demonstrations: ``get_scenario("feeding").demos(rng=...)``; the names in
  :func:`scenario_names`;
- one's own demonstrations: :func:`load_demos` / :func:`save_demos` (a folder of CSV or NPZ files);
- the container both return: :class:`Demos`.

Sub-packages: :mod:`scenarios.tasks` (the task definitions), :mod:`scenarios.demos`
(demonstration sets and files).
"""

from scenarios.demos import Demos, load_demos, save_demos
from scenarios.tasks import Scenario, get_scenario, scenario_names

__all__ = ["Demos", "Scenario", "get_scenario", "load_demos", "save_demos", "scenario_names"]
