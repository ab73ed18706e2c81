"""Execute Cartesian plans on a simulated Franka Panda: ruckig shaping, differential-IK QP,
PyBullet under computed torque, and a complete log of what happened.

The executor takes any plan of TCP positions over time (it knows nothing of how the plan was
made): :func:`load_plan` or :class:`Plan`, then :func:`execute`. ``python -m executor track``
does the same from the command line.
"""

from executor.brake import JointBrake
from executor.errors import (
    ExecutorError,
    PlanError,
    SettingsError,
    ShapingError,
    SimulationError,
)
from executor.faults import FAULTS
from executor.limits import CartesianLimits
from executor.loop import ExecutionResult, execute
from executor.plan import Plan, SampledPlan, circle_plan, load_plan
from executor.runlog import RunLog
from executor.settings import ExecutorSettings
from executor.shaping import CartesianShaper
from executor.timescaling import TimeScaling

__all__ = [
    "FAULTS",
    "CartesianLimits",
    "CartesianShaper",
    "ExecutionResult",
    "ExecutorError",
    "ExecutorSettings",
    "JointBrake",
    "Plan",
    "PlanError",
    "RunLog",
    "SampledPlan",
    "SettingsError",
    "ShapingError",
    "SimulationError",
    "TimeScaling",
    "circle_plan",
    "execute",
    "load_plan",
]
