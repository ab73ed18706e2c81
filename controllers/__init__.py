"""Panda model (Pinocchio) and the differential-IK QP (qpsolvers); no simulator here.

:class:`DiffIKController` is the controller to read (tasks and limits summed by
:func:`build_qp`, one solver call per period); :class:`FusedDiffIKController` computes the same
commands faster and is what the executor runs. The QP's pieces follow two contracts:
:class:`Task` (objective terms) and :class:`BoundLimit` / :class:`RowLimit` (constraints).
"""

from controllers.diffik import DiffIKController
from controllers.diffik_fused import FusedDiffIKController
from controllers.errors import (
    ControllerError,
    InvalidConfigurationError,
    QPError,
    QPInfeasibleError,
    UnknownSolverError,
    UnreachableTargetError,
)
from controllers.kinematics import Kinematics
from controllers.limits import (
    AccelerationLimit,
    BoundLimit,
    CartesianVelocityLimit,
    ConfigurationLimit,
    RowLimit,
    VelocityLimit,
    braking_velocity,
)
from controllers.panda import PandaModel
from controllers.panda_description import PandaLimits, panda_urdf_path
from controllers.qp import QPWorkspace, build_qp, solve_ik
from controllers.result import IKResult
from controllers.settings import IKSettings
from controllers.solvers import SUPPORTED_SOLVERS, solve_problem, unconstrained_solution
from controllers.tasks import DampingTask, FrameTask, PostureTask, Task

__all__ = [
    "SUPPORTED_SOLVERS",
    "AccelerationLimit",
    "BoundLimit",
    "CartesianVelocityLimit",
    "ConfigurationLimit",
    "ControllerError",
    "DampingTask",
    "DiffIKController",
    "FrameTask",
    "FusedDiffIKController",
    "IKResult",
    "IKSettings",
    "InvalidConfigurationError",
    "Kinematics",
    "PandaLimits",
    "PandaModel",
    "PostureTask",
    "QPError",
    "QPInfeasibleError",
    "QPWorkspace",
    "RowLimit",
    "Task",
    "UnknownSolverError",
    "UnreachableTargetError",
    "VelocityLimit",
    "braking_velocity",
    "build_qp",
    "panda_urdf_path",
    "solve_ik",
    "solve_problem",
    "unconstrained_solution",
]
