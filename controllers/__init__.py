"""Panda model (Pinocchio) and the differential-IK QP (qpsolvers); no simulator here."""

from controllers.diffik import DiffIKController, IKResult, IKSettings
from controllers.errors import (
    ControllerError,
    InvalidConfigurationError,
    QPError,
    QPInfeasibleError,
    UnknownSolverError,
    UnreachableTargetError,
)
from controllers.limits import (
    AccelerationLimit,
    CartesianVelocityLimit,
    ConfigurationLimit,
    VelocityLimit,
    braking_velocity,
)
from controllers.panda import Kinematics, PandaLimits, PandaModel, panda_urdf_path
from controllers.qp import (
    SUPPORTED_SOLVERS,
    QPWorkspace,
    build_qp,
    solve_ik,
    solve_problem,
    unconstrained_solution,
)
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
