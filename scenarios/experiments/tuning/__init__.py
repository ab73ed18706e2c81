"""Controller tuning: a multi-objective optuna search trading tracking error against smoothness.

Each trial executes one plan with controller settings drawn from
:data:`scenarios.experiments.tuning.space.SEARCH_SPACE` (the differential-IK task gains, damping
and posture weight, the computed-torque gains, the Cartesian shaping limits) and reports two
objectives, both minimized:

``tracking_rms_mm``
    RMS distance between the executed TCP and the plan (mm);
``executed_msa``
    mean squared Cartesian acceleration of the executed TCP (m^2/s^4, paper Sect. 4).

Lower shaping limits make the executed motion smoother but let it lag behind the plan, so the
two objectives conflict and the answer is a Pareto front, not a single best trial. Trials run
with the executor's time scaling off: with it on, a low limit would slow the whole plan down,
which lowers both objectives at the cost of a duration neither of them measures. A trial with
a fault or a limit violation is infeasible (optuna constraints), which teaches the sampler to
avoid such settings; one that tracked nothing (its start out of reach) is marked failed. The
controller's default settings are enqueued as the first trial of a new study, so the front can
be compared with them.

The study lives in an optuna storage (default ``sqlite:///runs/tune/study.db``): several
processes or machines given the same ``--storage`` URL and ``--study-name`` share one study
(give each its own ``--seed``). ``python -m scenarios tune --trials N --out DIR`` prints the
front and writes ``DIR/pareto.json`` and ``DIR/pareto.png``.

- :mod:`scenarios.experiments.tuning.space`: the searched settings and their mapping onto
  :class:`~executor.settings.ExecutorSettings`;
- :mod:`scenarios.experiments.tuning.study`: :func:`tune`, the study, its trials and front;
- :mod:`scenarios.experiments.tuning.report`: :func:`report`, ``pareto.json`` and
  ``pareto.png``.
"""

from scenarios.experiments.tuning.report import report
from scenarios.experiments.tuning.space import SEARCH_SPACE, settings_from_params, tuning_settings
from scenarios.experiments.tuning.study import OBJECTIVES, pareto_front, tune

__all__ = ["OBJECTIVES", "SEARCH_SPACE", "pareto_front", "report", "settings_from_params",
           "tune", "tuning_settings"]
