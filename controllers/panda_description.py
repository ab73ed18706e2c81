"""What describes the Panda before any model is built: URDF location, joint names and limits.

The URDF is example-robot-data's ``panda.urdf`` (the same file the simulator loads), found by
:func:`panda_urdf_path`; the joint velocity, acceleration, jerk and torque limits are Franka's
published figures, collected with the URDF's position limits in :class:`PandaLimits`.
"""

from __future__ import annotations

import importlib.metadata
import pathlib
import sysconfig
from dataclasses import dataclass

import numpy as np

from controllers.errors import InvalidConfigurationError

_URDF_RELATIVE = pathlib.Path(
    "cmeel.prefix", "share", "example-robot-data", "robots", "panda_description", "urdf",
    "panda.urdf",
)
ARM_JOINT_NAMES = [f"panda_joint{i}" for i in range(1, 8)]
FINGER_JOINT_NAMES = ["panda_finger_joint1", "panda_finger_joint2"]

# Franka's published joint limits (Franka Control Interface documentation), per joint 1..7.
FRANKA_V_MAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])  # rad/s
FRANKA_A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])  # rad/s^2
FRANKA_J_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])  # rad/s^3
FRANKA_TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])  # N m


def panda_urdf_path() -> pathlib.Path:
    """Locate example-robot-data's ``panda.urdf``.

    The 6.x wheel ships no Python loader, so the file is looked up first among the files the
    ``example-robot-data`` distribution installed, then under the interpreter's site-packages.

    Returns
    -------
    pathlib.Path
        Absolute path of ``panda_description/urdf/panda.urdf``.

    Raises
    ------
    InvalidConfigurationError
        If example-robot-data is not installed or the file is missing.
    """
    candidates: list[pathlib.Path] = []
    try:
        dist = importlib.metadata.distribution("example-robot-data")
        for f in dist.files or ():
            if pathlib.PurePosixPath(str(f)).parts[-4:] == _URDF_RELATIVE.parts[-4:]:
                candidates.append(pathlib.Path(str(dist.locate_file(f))))
    except importlib.metadata.PackageNotFoundError:
        pass
    for key in ("purelib", "platlib"):
        candidates.append(pathlib.Path(sysconfig.get_paths()[key]) / _URDF_RELATIVE)
    for path in candidates:
        if path.is_file():
            return path.resolve()
    raise InvalidConfigurationError(
        "panda.urdf not found: install example-robot-data (pip install example-robot-data) or "
        "pass urdf_path= explicitly"
    )


@dataclass(frozen=True)
class PandaLimits:
    """Joint and Cartesian limits of the Panda.

    Attributes
    ----------
    q_min, q_max : numpy.ndarray, shape (7,)
        Joint position limits (rad), read from the URDF.
    v_max, a_max, j_max : numpy.ndarray, shape (7,)
        Franka's published joint velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3)
        limits.
    tau_max : numpy.ndarray, shape (7,)
        Joint torque limits (N m).
    cartesian_v_max, cartesian_a_max, cartesian_j_max : float
        TCP translation limits (m/s, m/s^2, m/s^3).
    """

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray
    tau_max: np.ndarray
    cartesian_v_max: float = 1.7
    cartesian_a_max: float = 13.0
    cartesian_j_max: float = 6500.0

