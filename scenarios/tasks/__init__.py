"""The paper's tasks as demonstration sets, by name.

- :mod:`scenarios.tasks.registry`: :func:`get_scenario`, :func:`scenario_names` and the
  :class:`Scenario` interface every task offers;
- :mod:`scenarios.tasks.feeding`, :mod:`~scenarios.tasks.table_touch`,
  :mod:`~scenarios.tasks.shaking`: synthetic, seeded tasks built from
  :mod:`scenarios.tasks.strokes` (overlapping minimum-jerk strokes through via points);
- :mod:`scenarios.tasks.handwriting`: the LASA handwriting set (real human demonstrations);
- :mod:`scenarios.tasks.contexts`: :class:`ContextSpec`, each task's context components (name,
  unit, valid range), declared once in its task definition;
- :mod:`scenarios.tasks.folder`: :func:`demo_folder`, one's own demonstrations as a task.
"""

from scenarios.tasks.contexts import ContextComponent, ContextSpec
from scenarios.tasks.folder import DemoFolder, demo_folder
from scenarios.tasks.registry import SCENARIOS, Scenario, get_scenario, scenario_names

__all__ = ["SCENARIOS", "ContextComponent", "ContextSpec", "DemoFolder", "Scenario",
           "demo_folder", "get_scenario", "scenario_names"]
