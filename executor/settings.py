"""Configuration of an execution: :class:`ExecutorSettings`, validated when built."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from controllers.settings import IKSettings
from executor.errors import SettingsError
from executor.sim import SceneBox


@dataclass(frozen=True)
class ExecutorSettings:
    """Configuration of :func:`execute`.

    Attributes
    ----------
    rate_hz : float
        Control and simulation rate (Hz).
    solver : str
        QP solver of the differential IK ("daqp", "osqp", "proxqp").
    seed : int
        Seed of every random draw (only the optional measurement noise draws).
    gui : bool
        Show PyBullet's GUI and pace the loop to real time.
    settle_s : float
        Time held at the plan's first point before tracking (s).
    finish_s : float
        Longest time allowed to come to rest after the plan's last point (s).
    stop_s : float
        Longest time allowed to brake to rest after a fault (s).
    max_tracking_error_m : float
        Distance between the executed TCP and the shaped reference beyond which the target is
        declared unreachable and the arm stopped (m).
    kp, kd : float
        Computed-torque gains (1/s^2, 1/s); the default is critically damped at 30 rad/s.
    time_scaling : bool
        Slow infeasible plans down; if False they are shaped (delayed locally) instead.
    joint_time_scaling : bool
        Include the joint velocity/acceleration/jerk peaks, estimated by IK along the plan, in
        the time scaling (otherwise only the Cartesian limits).
    time_scaling_margin : float
        Fraction of each limit a slowed-down plan may use, in (0, 1]; the rest is headroom for
        feedback.
    junction_fraction : float
        Fraction of the Cartesian acceleration and jerk limits used to join a plan that starts
        in motion.
    cartesian_v_max, cartesian_a_max, cartesian_j_max : float or None
        TCP translation limits (m/s, m/s^2, m/s^3); None takes the robot's.
    measurement_noise_std : float
        Joint position measurement noise (rad), 0 = off.
    scene : tuple of dict
        Static boxes ``{"half_extents", "position", "rgba"}`` (see :class:`executor.sim.SceneBox`).
    plots : bool
        Write PNG plots into the run folder.
    ik : dict
        Extra :class:`controllers.diffik.IKSettings` fields (solver and dt come from above).
    """

    rate_hz: float = 1000.0
    solver: str = "daqp"
    seed: int = 0
    gui: bool = False
    settle_s: float = 0.3
    finish_s: float = 1.0
    stop_s: float = 1.0
    max_tracking_error_m: float = 0.02
    kp: float = 900.0
    kd: float = 60.0
    time_scaling: bool = True
    joint_time_scaling: bool = True
    time_scaling_margin: float = 0.8
    junction_fraction: float = 0.25
    cartesian_v_max: float | None = None
    cartesian_a_max: float | None = None
    cartesian_j_max: float | None = None
    measurement_noise_std: float = 0.0
    scene: tuple[Mapping[str, Any], ...] = ()
    plots: bool = True
    ik: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        positive = ("rate_hz", "max_tracking_error_m", "stop_s", "finish_s")
        nonnegative = ("settle_s", "kp", "kd", "measurement_noise_std")
        for name in positive + nonnegative:
            value = getattr(self, name)
            ok = isinstance(value, int | float) and np.isfinite(value)
            if not ok or value < 0 or (name in positive and value == 0):
                bound = "> 0" if name in positive else ">= 0"
                raise SettingsError(f"ExecutorSettings.{name} must be a finite number {bound}, "
                                    f"got {value!r}")
        for name in ("time_scaling_margin", "junction_fraction"):
            if not (0 < getattr(self, name) <= 1):
                raise SettingsError(f"ExecutorSettings.{name} must be in (0, 1], got "
                                    f"{getattr(self, name)!r}")
        if not isinstance(self.seed, int | np.integer):
            raise SettingsError(f"ExecutorSettings.seed must be an integer, got {self.seed!r}")
        unknown = set(self.ik) - set(IKSettings.__dataclass_fields__)
        if unknown or {"solver", "dt"} & set(self.ik):
            raise SettingsError(f"ExecutorSettings.ik: unknown or reserved fields "
                                f"{sorted(unknown | ({'solver', 'dt'} & set(self.ik)))}; "
                                "set solver and rate_hz directly")
        object.__setattr__(self, "scene", tuple(self.scene))
        for box in self.scene:
            SceneBox.from_dict(box)  # fail here, not once the simulator is being built

    def as_dict(self) -> dict[str, Any]:
        """Settings as plain JSON-friendly values."""
        d = asdict(self)
        d["scene"] = [dict(s) if isinstance(s, Mapping) else asdict(s) for s in self.scene]
        d["ik"] = dict(self.ik)
        return d


__all__ = ["ExecutorSettings"]
