"""The paper's tasks as demonstration sets, by name.

- :mod:`scenarios.tasks.registry`: :func:`get_scenario`, :func:`scenario_names` and the
  :class:`Scenario` interface every task offers;
- :mod:`scenarios.tasks.feeding`, :mod:`~scenarios.tasks.table_touch`,
  :mod:`~scenarios.tasks.shaking`: synthetic, seeded tasks built from
  :mod:`scenarios.tasks.strokes` (overlapping minimum-jerk strokes through via points);
- :mod:`scenarios.tasks.handwriting`: the LASA handwriting set (real human demonstrations).
"""

from scenarios.tasks.registry import SCENARIOS, Scenario, get_scenario, scenario_names

__all__ = ["SCENARIOS", "Scenario", "get_scenario", "scenario_names"]
