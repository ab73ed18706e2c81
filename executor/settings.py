"""Configuration of an execution: :class:`ExecutorSettings`, validated where it is built.

Every numeric setting has a documented range (:data:`RANGES`) and is checked when the settings
are constructed, so that a bad value is refused before anything is sampled, allocated or
simulated. The ranges bound the cost of a run: with a plan's duration capped by
``max_plan_duration_s`` and the rate by :data:`RATE_RANGE_HZ`, a run's tick count is bounded
before it starts (:func:`executor.prepare.check_run_size` refuses what would not fit in
``max_log_mb``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from controllers.errors import ControllerError
from controllers.settings import IKSettings
from controllers.solvers import SUPPORTED_SOLVERS, check_solver
from executor.errors import SettingsError
from executor.plants import PLANT_GAINS, PLANTS
from executor.sim import SceneBox

#: Control and simulation rates accepted (Hz): below 100 Hz the computed-torque loop at the
#: default gains (30 rad/s) is too coarse; above 10 kHz a run costs ten times a 1 kHz one
#: for no gain in what is measured.
RATE_RANGE_HZ = (100.0, 10_000.0)
#: Longest settle, finish and stop phases (s).
MAX_PHASE_S = 60.0
#: Default cap on a plan's own duration (s), and on the memory of its log (MB).
DEFAULT_MAX_PLAN_DURATION_S = 600.0
DEFAULT_MAX_LOG_MB = 1024.0

#: ``name -> (low, high, low_inclusive)`` for every numeric setting; None for no bound.
RANGES: dict[str, tuple[float | None, float | None, bool]] = {
    "rate_hz": (*RATE_RANGE_HZ, True),
    "settle_s": (0.0, MAX_PHASE_S, True),
    "finish_s": (0.0, MAX_PHASE_S, False),
    "stop_s": (0.0, MAX_PHASE_S, False),
    "max_tracking_error_m": (0.0, 1.0, False),
    "max_deviation_m": (0.0, 1.0, False),
    "kp": (0.0, 1e6, True),
    "kd": (0.0, 1e4, True),
    "time_scaling_margin": (0.0, 1.0, False),
    "junction_fraction": (0.0, 1.0, False),
    "measurement_noise_std": (0.0, 0.01, True),
    "estimator_accel_std": (0.0, 1e3, False),
    "max_plan_duration_s": (0.0, None, False),
    "max_log_mb": (0.0, None, False),
    "mismatch": (0.0, 0.5, True),
    "payload_mass_kg": (0.0, 3.0, True),
}
#: Largest distance of a payload's centre of mass from the hand frame (m).
MAX_PAYLOAD_OFFSET_M = 0.5
_OPTIONAL = ("cartesian_v_max", "cartesian_a_max", "cartesian_j_max")


@dataclass(frozen=True)
class ExecutorSettings:
    """Configuration of :func:`executor.execute`.

    Attributes
    ----------
    rate_hz : float
        Control and simulation rate (Hz), in :data:`RATE_RANGE_HZ`.
    solver : str
        QP solver of the differential IK ("daqp", "osqp", "proxqp").
    seed : int
        Seed of every random draw (only the optional measurement noise draws), >= 0.
    gui : bool
        Show PyBullet's GUI and pace the loop to real time.
    settle_s : float
        Time held at the plan's first point before tracking (s), in [0, 60].
    finish_s : float
        Longest time allowed to come to rest after the plan's last point (s), in (0, 60].
    stop_s : float
        Longest time allowed to brake to rest after a fault (s), in (0, 60].
    max_tracking_error_m : float
        Distance between the executed TCP and the shaped reference beyond which the target is
        declared unreachable and the arm stopped (m), in (0, 1].
    max_deviation_m : float
        Largest distance between the executed TCP and the (time-scaled) plan for a run to count
        as ``ok`` (m), in (0, 1]; beyond it the run ends ``deviated`` (docs/design.md,
        "Executor: honest status and collisions").
    kp, kd : float or None
        Computed-torque gains (1/s^2, 1/s); None takes the plant's
        (:data:`executor.plants.PLANT_GAINS`, critically damped at 30 rad/s on the ideal plant,
        50 rad/s on the panda plant; docs/design.md, "Executor: gains for the realistic
        plant").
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
        in motion, in (0, 1].
    cartesian_v_max, cartesian_a_max, cartesian_j_max : float or None
        TCP translation limits (m/s, m/s^2, m/s^3); None takes the robot's.
    measurement_noise_std : float
        Standard deviation of the joint encoders' position noise (rad), in [0, 0.01]; 0 is ideal
        sensing (the controller sees the simulator's state). Above 0 the controller, watchdog
        and brake see a Kalman estimate (:mod:`executor.sensing`).
    estimator_accel_std : float
        Standard deviation of the acceleration the estimator's model does not know (rad/s^2),
        > 0: its process noise.
    max_plan_duration_s : float
        Longest plan accepted (s, the plan's own timing), > 0; default 600 s.
    max_log_mb : float
        Largest log a run may allocate (MB), > 0; default 1024 MB (about 18 minutes at 1 kHz).
    plant : str
        The simulated arm, one of :data:`executor.plants.PLANTS`: ``"ideal"`` (the controller's
        own model in PyBullet, the library default) or ``"panda"`` (the identified Panda with
        friction and Franka's actuation interface, the command line's default; docs/design.md,
        "Executor: the realistic plant").
    mismatch : float
        ``panda`` only: seeded random scaling (stream of ``seed``) of each moving link's mass
        and inertia and of each joint's friction by a factor in ``[1 - mismatch, 1 + mismatch]``,
        in [0, 0.5].
    payload_mass_kg : float
        ``panda`` only: mass fixed to the hand (kg), in [0, 3] (the Panda's rated payload).
    payload_com_m : tuple of float
        Its centre of mass in the ``panda_hand`` frame (m), each within 0.5 m.
    payload_known : bool
        Whether the controller's model carries the payload too.
    friction_feedforward : bool
        ``panda`` only: the controller adds the identified joint friction (Gaz et al., at the
        reference velocity) to its torque; the ideal plant has no friction to compensate.
    scene : tuple of dict
        Static boxes ``{"half_extents", "position", "rgba", "collision"}`` (see
        :class:`executor.sim.SceneBox`); the arm touching a box with ``collision`` true is the
        fault ``collision``.
    plots : bool
        Write PNG plots into the run folder.
    reference_worker : bool
        Compute the chain shaper -> QP in a worker process, in parallel with the control loop
        (:mod:`executor.reference_pipelined`), where forking is safe and pays off; otherwise,
        and if False, a batch ahead in the loop's process. The runs are the same bit for bit;
        the summary's ``reference`` says which ran.
    ik : dict
        Extra :class:`controllers.settings.IKSettings` fields (solver and dt come from above).

    Raises
    ------
    SettingsError
        On an unknown solver, a negative or non-integer seed, a value outside its range or not
        finite, an unknown ``ik`` field or a bad scene box.
    """

    rate_hz: float = 1000.0
    solver: str = "daqp"
    seed: int = 0
    gui: bool = False
    settle_s: float = 0.3
    finish_s: float = 1.0
    stop_s: float = 1.0
    max_tracking_error_m: float = 0.02
    max_deviation_m: float = 0.005
    kp: float | None = None
    kd: float | None = None
    time_scaling: bool = True
    joint_time_scaling: bool = True
    time_scaling_margin: float = 0.8
    junction_fraction: float = 0.25
    cartesian_v_max: float | None = None
    cartesian_a_max: float | None = None
    cartesian_j_max: float | None = None
    measurement_noise_std: float = 0.0
    estimator_accel_std: float = 2.0
    max_plan_duration_s: float = DEFAULT_MAX_PLAN_DURATION_S
    max_log_mb: float = DEFAULT_MAX_LOG_MB
    plant: str = "ideal"
    mismatch: float = 0.0
    payload_mass_kg: float = 0.0
    payload_com_m: tuple[float, float, float] = (0.0, 0.0, 0.1)
    payload_known: bool = False
    friction_feedforward: bool = False
    scene: tuple[Mapping[str, Any], ...] = ()
    plots: bool = True
    reference_worker: bool = True
    ik: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        gains = PLANT_GAINS.get(self.plant, PLANT_GAINS["ideal"])
        for name, default in zip(("kp", "kd"), gains, strict=True):
            if getattr(self, name) is None:
                object.__setattr__(self, name, default)
        for name, (low, high, low_inclusive) in RANGES.items():
            _check_range(name, getattr(self, name), low, high, low_inclusive)
        for name in _OPTIONAL:
            value = getattr(self, name)
            if value is not None:
                _check_range(name, value, 0.0, None, False)
        if self.solver not in SUPPORTED_SOLVERS:
            raise SettingsError(f"ExecutorSettings.solver: unknown QP solver {self.solver!r}; "
                                f"choose one of {', '.join(SUPPORTED_SOLVERS)}")
        try:
            check_solver(self.solver)
        except ControllerError as exc:
            raise SettingsError(f"ExecutorSettings.solver: {exc}") from exc
        if self.plant not in PLANTS:
            raise SettingsError(f"ExecutorSettings.plant: unknown plant {self.plant!r}; choose "
                                f"one of {', '.join(PLANTS)}")
        if (isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer)
                or self.seed < 0):
            raise SettingsError(f"ExecutorSettings.seed must be an integer >= 0, got "
                                f"{self.seed!r}")
        com = np.asarray(self.payload_com_m, dtype=float) if _numbers(self.payload_com_m) else None
        if com is None or com.shape != (3,) or not np.all(np.abs(com) <= MAX_PAYLOAD_OFFSET_M):
            raise SettingsError(f"ExecutorSettings.payload_com_m must be 3 numbers within "
                                f"{MAX_PAYLOAD_OFFSET_M:g} m, got {self.payload_com_m!r}")
        object.__setattr__(self, "payload_com_m", tuple(float(x) for x in com))
        if self.plant == "ideal" and (self.mismatch > 0 or self.payload_mass_kg > 0):
            raise SettingsError("ExecutorSettings: mismatch and payload_mass_kg need "
                                "plant='panda' (the ideal plant is the controller's model)")
        for name in ("gui", "time_scaling", "joint_time_scaling", "plots", "payload_known",
                     "friction_feedforward", "reference_worker"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise SettingsError(f"ExecutorSettings.{name} must be true or false, got "
                                    f"{getattr(self, name)!r}")
        if not isinstance(self.ik, Mapping):
            raise SettingsError(f"ExecutorSettings.ik must be a dict, got {self.ik!r}")
        unknown = set(self.ik) - set(IKSettings.__dataclass_fields__)
        if unknown or {"solver", "dt"} & set(self.ik):
            raise SettingsError(f"ExecutorSettings.ik: unknown or reserved fields "
                                f"{sorted(unknown | ({'solver', 'dt'} & set(self.ik)))}; "
                                "set solver and rate_hz directly")
        object.__setattr__(self, "scene", tuple(self.scene))
        for box in self.scene:
            SceneBox.from_dict(box)  # fail here, not once the simulator is being built

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return 1.0 / self.rate_hz

    def ik_settings(self) -> IKSettings:
        """The controller's settings: solver and period from here, the rest from :attr:`ik`.

        Raises
        ------
        SettingsError
            If the ``ik`` fields are out of their ranges.
        """
        # The watchdog allows for the brake's jerk ramp at 0.8 of the limits; the IK brakes
        # toward a position limit at 0.7 of the acceleration limit and keeps 0.01 rad inside,
        # so that a reference riding its braking curve never trips it (docs/design.md,
        # "Executor: brake").
        fields = {"position_margin": 0.01, "braking_fraction": 0.7, **self.ik}
        try:
            return IKSettings(solver=self.solver, dt=self.dt, **fields)
        except (ControllerError, TypeError) as exc:
            raise SettingsError(f"invalid controller settings: {exc}") from exc

    def as_dict(self) -> dict[str, Any]:
        """Settings as plain JSON-friendly values."""
        d = asdict(self)
        d["scene"] = [dict(s) if isinstance(s, Mapping) else asdict(s) for s in self.scene]
        d["ik"] = dict(self.ik)
        d["payload_com_m"] = list(self.payload_com_m)
        return d


def _numbers(value: object) -> bool:
    try:
        return bool(np.all(np.isfinite(np.asarray(value, dtype=float))))
    except (TypeError, ValueError):
        return False


def _check_range(name: str, value: object, low: float | None, high: float | None,
                 low_inclusive: bool) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise SettingsError(f"ExecutorSettings.{name} must be a number, got {value!r}")
    value = float(value)
    ok = math.isfinite(value)
    if ok and low is not None:
        ok = value >= low if low_inclusive else value > low
    if ok and high is not None:
        ok = value <= high
    if not ok:
        bracket = "[" if low_inclusive else "("
        upper = "inf)" if high is None else f"{high:g}]"
        raise SettingsError(f"ExecutorSettings.{name} must be a finite number in "
                            f"{bracket}{0.0 if low is None else low:g}, {upper}, got {value!r}")


__all__ = ["DEFAULT_MAX_LOG_MB", "DEFAULT_MAX_PLAN_DURATION_S", "MAX_PAYLOAD_OFFSET_M",
           "MAX_PHASE_S", "RANGES",
           "RATE_RANGE_HZ", "ExecutorSettings"]
