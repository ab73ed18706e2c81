"""Execute Cartesian plans on a simulated Franka Panda: ruckig shaping, differential-IK QP,
PyBullet under computed torque, and a complete log of what happened.

The executor takes any plan of TCP positions over time (it knows nothing of how the plan was
made): :func:`load_plan` or :class:`Plan`, then :func:`execute` with
:class:`ExecutorSettings`. ``python -m executor track`` does the same from the command line.
A run's ``status`` is one of :data:`STATUSES`; run folders follow :mod:`executor.runfolder`.
The simulated arm is a :class:`Plant` (:mod:`executor.plants`); what the controller knows of it
comes from a :class:`StateEstimator` (:mod:`executor.sensing`).
"""

from executor.brake import JointBrake
from executor.errors import (
    ExecutorError,
    PlanError,
    RunFolderBusyError,
    RunFolderError,
    SettingsError,
    ShapingError,
    SimulationError,
)
from executor.execution import ExecutionResult, execute
from executor.limits import CartesianLimits
from executor.plan import Plan, SampledPlan, circle_plan, load_plan
from executor.plant import Contact, Plant
from executor.reference import PlanCurve
from executor.runfolder import RunFolder, amend_run_folder, open_run_folder
from executor.runlog import RunLog
from executor.sensing import StateEstimator
from executor.settings import ExecutorSettings
from executor.shaping import CartesianShaper
from executor.status import FAULTS, STATUSES, exit_code
from executor.timescaling import TimeScaling

__all__ = [
    "FAULTS",
    "STATUSES",
    "CartesianLimits",
    "CartesianShaper",
    "Contact",
    "ExecutionResult",
    "ExecutorError",
    "ExecutorSettings",
    "JointBrake",
    "Plan",
    "PlanCurve",
    "PlanError",
    "Plant",
    "RunFolder",
    "RunFolderBusyError",
    "RunFolderError",
    "RunLog",
    "SampledPlan",
    "SettingsError",
    "ShapingError",
    "SimulationError",
    "StateEstimator",
    "TimeScaling",
    "amend_run_folder",
    "circle_plan",
    "execute",
    "exit_code",
    "load_plan",
    "open_run_folder",
]
