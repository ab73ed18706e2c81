"""The learn -> sample -> execute pipeline of a scenario.

- :mod:`scenarios.pipeline.fit`: :func:`fit_scenario_model`, a scenario's writhe ProMP fitted
  with its model defaults;
- :mod:`scenarios.pipeline.plans`: :func:`plan_from_samples`, an executor plan from one sampled
  trajectory, and the sampling modes a plan can be drawn in (:data:`PLAN_MODES`);
- :mod:`scenarios.pipeline.run`: :func:`run_scenario`, the whole run behind
  ``python -m executor run SCENARIO`` (learn, sample, execute, write the run folder and the
  model's figures).
"""

from scenarios.pipeline.fit import fit_scenario_model
from scenarios.pipeline.plans import PLAN_MODES, plan_from_samples
from scenarios.pipeline.run import ScenarioRun, check_context, run_scenario

__all__ = ["PLAN_MODES", "ScenarioRun", "check_context", "fit_scenario_model",
           "plan_from_samples", "run_scenario"]
