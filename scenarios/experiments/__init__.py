"""The paper's experiments and the controller tuning, as library functions.

- :mod:`scenarios.experiments.msa_table`: :func:`msa_table`, the MSA table of Sect. 4 for every
  sampling mode, planned and (``execute_k``) executed;
- :mod:`scenarios.experiments.reps_learning`: :func:`reps_experiment`, REPS on a new goal
  (Eq. (23), Fig. 16);
- :mod:`scenarios.experiments.quickstart`: :func:`quickstart`, the model alone on helical demos;
- :mod:`scenarios.experiments.tuning`: the multi-objective controller search;
- :mod:`scenarios.experiments.outputs`: JSON and Markdown plumbing they share.

Their command lines are ``python -m scenarios msa-table | reps | quickstart | tune``.
"""

from scenarios.experiments.msa_table import msa_table
from scenarios.experiments.quickstart import quickstart
from scenarios.experiments.reps_learning import reps_experiment

__all__ = ["msa_table", "quickstart", "reps_experiment"]
