"""Panda model (Pinocchio) and the differential-IK QP (qpsolvers); no simulator here."""

from controllers.diffik import DiffIKController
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
    CartesianVelocityLimit,
    ConfigurationLimit,
    VelocityLimit,
    braking_velocity,
)
from controllers.panda import PandaModel
from controllers.panda_description import PandaLimits, panda_urdf_path
from controllers.qp import QPWorkspace, build_qp, solve_ik
from controllers.result import IKResult
from controllers.settings import IKSettings
from controllers.solvers import SUPPORTED_SOLVERS, solve_problem, unconstrained_solution
from controllers.tasks import DampingTask, FrameTask, PostureTask

__all__ = [
    "SUPPORTED_SOLVERS",
    "AccelerationLimit",
    "CartesianVelocityLimit",
    "ConfigurationLimit",
    "ControllerError",
    "DampingTask",
    "DiffIKController",
    "FrameTask",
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
