"""The paper's experiments and the controller tuning, as library functions.

- :mod:`scenarios.experiments.msa_table`: :func:`msa_table`, the MSA table of Sect. 4 for every
  sampling mode and its no-writhe controls, planned and (``execute_k``) executed; the writhe's
  own effect in :mod:`~scenarios.experiments.effects`;
- :mod:`scenarios.experiments.targeting`: :func:`targeting`, asking the model for a writhe and
  measuring what comes out;
- :mod:`scenarios.experiments.reps_learning`: :func:`reps_experiment`, REPS on a new goal
  (Eq. (23), Fig. 16) in weight space, with writhe modulation and in writhe space
  (:mod:`~scenarios.experiments.search_spaces`), its report in
  :mod:`~scenarios.experiments.reps_report`;
- :mod:`scenarios.experiments.rollouts`: planned trajectories executed through the batch runner;
- :mod:`scenarios.experiments.provenance`: the plant and code executed numbers came from;
- :mod:`scenarios.experiments.quickstart`: :func:`quickstart`, the model alone on helical demos;
- :mod:`scenarios.experiments.tuning`: the multi-objective controller search;
- :mod:`scenarios.experiments.outputs`: JSON and Markdown plumbing they share.

Their command lines are ``python -m scenarios msa-table | reps | targeting | quickstart | tune``.
"""

from scenarios.experiments.msa_table import msa_table
from scenarios.experiments.quickstart import quickstart
from scenarios.experiments.reps_learning import reps_experiment
from scenarios.experiments.targeting import targeting

__all__ = ["msa_table", "quickstart", "reps_experiment", "targeting"]
