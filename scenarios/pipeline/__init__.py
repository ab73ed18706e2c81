"""The learn -> sample -> execute pipeline of a scenario.

- :mod:`scenarios.pipeline.fit`: :func:`fit_scenario_model`, a scenario's writhe ProMP fitted
  with its model defaults (:func:`model_params`; :func:`fit_demos` for any demonstrations);
- :mod:`scenarios.pipeline.plans`: :func:`plan_from_samples`, an executor plan from one sampled
  trajectory, and the sampling modes a plan can be drawn in (:data:`PLAN_MODES`);
- :mod:`scenarios.pipeline.run`: :func:`run_scenario`, the whole run behind
  ``python -m executor run SCENARIO|DIR`` (learn or reuse a model, sample, execute, write the
  run folder and the model's figures).
"""

from scenarios.pipeline.fit import fit_demos, fit_scenario_model, model_params
from scenarios.pipeline.plans import PLAN_MODES, plan_from_samples, sample_plan
from scenarios.pipeline.run import ScenarioRun, check_context, run_scenario

__all__ = ["PLAN_MODES", "ScenarioRun", "check_context", "fit_demos", "fit_scenario_model",
           "model_params", "plan_from_samples", "run_scenario", "sample_plan"]
