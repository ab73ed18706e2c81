"""Executing a Cartesian plan on the simulated Panda: plan -> shape -> QP -> step -> record.

:func:`execute` is the entry point (a Python API for batch use, no files unless ``out_dir``);
:func:`run_control_loop` is the loop itself. One run has four phases:

``settle``
    The arm is placed at the IK solution of the plan's first point and held there under
    control, so gravity and the controller's transients are gone before the plan starts.
``track``
    Every tick: the shaper advances the Cartesian reference (ruckig), the differential-IK QP
    turns it into a joint velocity command, computed torque tracks the resulting joint
    reference, the simulator steps, the tick is recorded.
``finish``
    After the plan's last point the shaped reference comes to rest there, then is held briefly.
``stop``
    On a fault the Cartesian chain is abandoned and the joints are braked to rest within their
    acceleration and jerk limits (ruckig's velocity interface), then held.

Joint control is computed torque, ``τ = RNEA(q, q̇, q̈_ff + Kp (q_ref − q) + Kd (q̇_ref − q̇))``
clipped to the torque limits. The QP integrates its own command (``q_ref``), so it produces a
smooth joint reference regardless of the tracking error; the executed motion and its tracking
error are then what the dynamics and the torque limits allow.

Cost: a tick does what the next tick or the safety checks need (ruckig, the QP, RNEA, one
simulator step and readout, the TCP position for the watchdog) and records its measured values
as one row; what is only logged (time, plan reference, tracking error, the TCP's velocity,
acceleration and orientation) is computed from the recorded rows after the run, inside the
loop's timing. The QP works at its own joint reference ``q_ref``, the recording and torques at
the measured ``q``, so the two share no kinematics.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from controllers.diffik import DiffIKController, IKSettings
from controllers.errors import (
    ControllerError,
    InvalidConfigurationError,
    QPError,
    QPInfeasibleError,
    UnreachableTargetError,
)
from controllers.panda import PandaModel
from executor.errors import ExecutorError, PlanError, SettingsError, ShapingError, SimulationError
from executor.plan import Plan, SampledPlan
from executor.runlog import (
    PHASES,
    QP_STATUSES,
    RunLog,
    RunRecorder,
    finish_run_folder,
    limit_violations,
    mean_squared_acceleration,
    start_run_folder,
    write_json,
)
from executor.shaping import (
    CartesianLimits,
    CartesianShaper,
    JointBrake,
    TimeScaling,
    cartesian_ratios,
    joint_ratios,
    resolve_joint_path,
    time_scaling,
)
from executor.sim import PandaSim, SceneBox

logger = logging.getLogger(__name__)

FAULTS = ("unreachable", "qp_infeasible", "qp_error", "joint_limit", "nan", "shaping_error",
          "simulation_error")
SETTLE, TRACK, FINISH, STOP = (PHASES.index(p) for p in ("settle", "track", "finish", "stop"))
QP_OK, QP_INFEASIBLE, QP_FAILED, QP_NOT_RUN = range(len(QP_STATUSES))
# Time the final pose is held after coming to rest, at the end of finish and of stop (s).
_HOLD_S = 0.1
# Slack on "cannot stop before the joint limit" (rad): below encoder resolution, above rounding.
_JOINT_LIMIT_TOL = 1e-3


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


@dataclass
class ExecutionResult:
    """The outcome of one execution.

    Attributes
    ----------
    summary : dict
        The metrics of ``summary.json`` (status, tracking, MSA, limits, timing).
    log : RunLog
        The per-tick arrays (``log["tcp_pos"]`` (n, 3), ...; ``log.to_frame()``).
    plan : Plan
        The plan as given.
    reference : SampledPlan or None
        The time-scaled reference on the control grid (None if the run never started).
    out_dir : pathlib.Path or None
        The run folder, if one was written.
    """

    summary: dict
    log: RunLog
    plan: Plan
    reference: SampledPlan | None
    out_dir: Path | None = None

    @property
    def status(self) -> str:
        """"ok" or the fault's name (one of :data:`FAULTS`)."""
        return self.summary["status"]

    @property
    def ok(self) -> bool:
        """True if the plan was executed to its end without a fault."""
        return self.status == "ok"


class Fault(ExecutorError):
    """What made the loop stop the arm; returned in results, raised only inside the loop.

    Attributes
    ----------
    kind : str
        One of :data:`FAULTS`.
    message : str
        What happened and the numbers behind it.
    tick : int
        Control tick at which it was detected.
    """

    def __init__(self, kind: str, message: str, tick: int) -> None:
        super().__init__(message)
        self.kind, self.message, self.tick = kind, message, tick


@dataclass
class RunSetup:
    """Everything the loop needs that is computed before it starts (by :func:`execute`).

    Attributes
    ----------
    robot : PandaModel
    reference : SampledPlan
        The time-scaled reference on the control grid.
    rotations : numpy.ndarray, shape (n_steps, 3, 3), or None
        Target orientations; None holds the starting one.
    omega : numpy.ndarray, shape (n_steps, 3), or None
        Base-frame angular velocity over each period (rad/s).
    q_start : numpy.ndarray, shape (7,)
        IK solution at the plan's first point (rad).
    cartesian : CartesianLimits
    scaling : TimeScaling
    unreachable_at_s : float or None
        Plan time (s) from which IK finds no configuration.
    unreachable_tick : int or None
        The reference tick of that time, after time scaling.
    """

    robot: PandaModel
    reference: SampledPlan
    rotations: np.ndarray | None
    omega: np.ndarray | None
    q_start: np.ndarray
    cartesian: CartesianLimits
    scaling: TimeScaling
    unreachable_at_s: float | None
    unreachable_tick: int | None


def execute(plan: Plan, settings: ExecutorSettings | None = None,
            out_dir: str | Path | None = None, *, robot: PandaModel | None = None
            ) -> ExecutionResult:
    """Execute a Cartesian plan on the simulated Panda and measure how it went.

    Parameters
    ----------
    plan : Plan
        TCP positions (and optionally orientations) over time, in the base frame.
    settings : ExecutorSettings, optional
        Defaults: 1 kHz, DAQP, headless, seed 0.
    out_dir : str or pathlib.Path, optional
        Run folder to write (``log.parquet``, ``summary.json``, ``plan.csv``, plots); None
        writes nothing, for batches of rollouts.
    robot : PandaModel, optional
        A model to reuse across calls (loading one takes tens of ms).

    Returns
    -------
    ExecutionResult
        ``status`` is "ok" or the fault that stopped the arm; faults are results, not
        exceptions.

    Raises
    ------
    PlanError
        If ``plan`` is not a :class:`Plan`.
    SettingsError
        On invalid settings.
    SimulationError
        If the simulator cannot be set up.
    """
    if not isinstance(plan, Plan):
        raise PlanError(f"execute() needs an executor.plan.Plan, got {type(plan).__name__}; "
                        "build one with Plan(t, position) or load_plan(path)")
    settings = ExecutorSettings() if settings is None else settings
    if not isinstance(settings, ExecutorSettings):
        raise SettingsError(f"settings must be ExecutorSettings, got {type(settings).__name__}")
    robot = PandaModel() if robot is None else robot
    try:
        ik_settings = IKSettings(solver=settings.solver, dt=1.0 / settings.rate_hz,
                                 **settings.ik)
    except ControllerError as exc:
        raise SettingsError(f"invalid controller settings: {exc}") from exc
    out = (None if out_dir is None
           else start_run_folder(out_dir, plan, settings.as_dict()))
    recorder = RunRecorder(0)
    try:
        try:
            setup = _prepare(plan, settings, robot)
        except Fault as fault:
            # The plan's first point is out of reach: the arm is never moved.
            return _conclude(plan, settings, None, recorder.log(), fault, {}, out)
        recorder = RunRecorder(_capacity(setup.reference.n_steps, settings))
        with PandaSim(robot.urdf_path, robot.joint_names, settings.rate_hz, settings.gui,
                      settings.scene, settings.measurement_noise_std,
                      np.random.default_rng(settings.seed)) as sim:
            controller = DiffIKController(robot, ik_settings)
            shaper = CartesianShaper(setup.reference, setup.cartesian,
                                     settings.junction_fraction)
            fault, timing = run_control_loop(setup, sim, controller, shaper, recorder,
                                             settings)
        return _conclude(plan, settings, setup, recorder.log(), fault,
                         {**timing, "shaper_limited_ticks": shaper.n_limited,
                          "shaper_junctions": shaper.n_junctions}, out)
    except BaseException as exc:
        if out is not None:
            _write_crashed(out, recorder, settings, exc)
        raise


def run_control_loop(setup: RunSetup, sim: PandaSim, controller: DiffIKController,
                     shaper: CartesianShaper, rec: RunRecorder,
                     settings: ExecutorSettings) -> tuple[Fault | None, dict]:
    """The control loop: shape -> QP -> computed torque -> simulator step -> record.

    Parameters
    ----------
    setup : RunSetup
        Reference, start configuration and limits from :func:`execute`.
    sim : PandaSim
    controller : DiffIKController
    shaper : CartesianShaper
    rec : RunRecorder
        Filled one row per tick; ``rec.n`` is the number of ticks on return.
    settings : ExecutorSettings

    Returns
    -------
    fault : Fault or None
        What stopped the arm, None if the plan ran to its end.
    timing : dict
        ``wall_s`` and ``cpu_s`` (process CPU time) of the loop.
    """
    robot, ref = setup.robot, setup.reference
    model, data, tcp = robot.model, robot.data, robot.tcp_frame_id
    lim = robot.limits
    dt = ref.dt
    kp, kd = float(settings.kp), float(settings.kd)
    n_settle = int(round(settings.settle_s / dt))
    n_ref = ref.n_steps
    n_hold = int(round(_HOLD_S / dt))
    brake = JointBrake(lim.a_max, lim.j_max, dt)
    watchdog = _Watchdog(lim, settings.max_tracking_error_m)
    # Arithmetic on 3- and 7-vectors is done on lists of Python floats (suffix _l): at that
    # size the numpy calls of an expression cost more than its arithmetic looped over the
    # elements (twice as much for the computed torque's), and element by element these are
    # the same IEEE operations as the array expressions. Arrays are made only where Pinocchio
    # and the controller take them.
    tau_lo, tau_hi = (-lim.tau_max).tolist(), lim.tau_max.tolist()
    zero3 = [0.0, 0.0, 0.0]
    rotations, omegas, unreachable_tick = setup.rotations, setup.omega, setup.unreachable_tick

    sim.reset(setup.q_start)
    controller.reset(setup.q_start)
    q, dq = sim.read()
    q_l, dq_l = q.tolist(), dq.tolist()
    q_ref = setup.q_start.copy()  # joint reference at this tick (array: the QP's input)
    q_ref_l, dq_ref_l = q_ref.tolist(), [0.0] * robot.nq
    ddq_prev = [0.0] * robot.nq
    p0 = ref.position[0].tolist()
    shaped_l, shaped_vel_l, shaped_acc_l = p0, zero3, zero3  # shaped TCP state at this tick
    shaped = np.array(shaped_l)
    phase, fault, hold_left = SETTLE, None, n_hold
    k_finish_max = n_ref + int(round(settings.finish_s / dt))
    wall0, cpu0 = time.perf_counter(), time.process_time()
    try:
        for i in range(rec.capacity):
            k = i - n_settle  # reference tick (negative while settling)
            if phase == SETTLE and k >= 0:
                phase = TRACK
            if phase == TRACK and k >= n_ref:
                phase = FINISH
            kr = min(max(k, 0), n_ref - 1)
            t_tick = time.perf_counter()
            qp_status, qp_us, limited = QP_NOT_RUN, 0.0, False

            # 1. shape the Cartesian reference for the next tick, 2. solve the QP for it.
            if phase != STOP:
                try:
                    if phase == SETTLE:
                        nxt_l, nxt_vel_l, nxt_acc_l = p0, zero3, zero3
                    elif unreachable_tick is not None and k + 1 >= unreachable_tick:
                        raise Fault("unreachable", f"IK finds no configuration for the plan from "
                                     f"t = {setup.unreachable_at_s:.3f} s (plan time) on: stopping "
                                     "where it leaves the workspace", i)
                    else:
                        nxt_l, nxt_vel_l, nxt_acc_l, limited = shaper.advance(k + 1)
                    # The command is held for one period, so the feedforward that lands exactly on
                    # the next shaped point is the secant velocity, and the target is this tick's.
                    secant = np.array([(b - a) / dt
                                       for a, b in zip(shaped_l, nxt_l, strict=True)])
                    rotation = None if rotations is None else rotations[kr]
                    omega = None if omegas is None or phase != TRACK else omegas[kr]
                    res = controller.step(q_ref, shaped, secant, rotation, omega)
                    qp_status, qp_us = QP_OK, res.solve_time_us
                    q_next, dq_next = res.q_next, res.dq
                except (Fault, ShapingError, ControllerError) as exc:
                    fault = _as_fault(exc, i)
                    qp_status = {"qp_infeasible": QP_INFEASIBLE, "qp_error": QP_FAILED}.get(
                        fault.kind, QP_NOT_RUN)
                    phase = STOP
                    # Brake from where the arm is, not from where the reference wanted it.
                    brake.start(q, dq, ddq_prev)
                    q_ref_l, dq_ref_l = q_l, dq_l
            if phase == STOP:
                nxt_l, nxt_vel_l, nxt_acc_l = shaped_l, zero3, zero3
                q_next, dq_next, _ = brake.step()
            tick_us = 1e6 * (time.perf_counter() - t_tick)
            dq_next_l = dq_next.tolist()

            # 3. computed torque on the joint reference, 4. one simulator step.
            ddq_des = np.array([(a - b) / dt + kp * (c - e) + kd * (b - f) for a, b, c, e, f
                                in zip(dq_next_l, dq_ref_l, q_ref_l, q_l, dq_l, strict=True)])
            tau_cmd_l = pin.rnea(model, data, q, dq, ddq_des).tolist()
            # Clipped as np.minimum(np.maximum(x, lo), hi) does, NaN included (it fails both
            # tests and stays NaN); comparisons, not min()/max() calls, at a third of the cost.
            tau_l = [lo if x < lo else hi if x > hi else x
                     for x, lo, hi in zip(tau_cmd_l, tau_lo, tau_hi, strict=True)]
            try:
                sim.step(tau_l)
            except SimulationError as exc:
                fault = Fault("simulation_error", str(exc), i)
                break
            q_new, dq_new = sim.read()
            q_new_l, dq_new_l = q_new.tolist(), dq_new.tolist()
            ddq_l = [(b - a) / dt for a, b in zip(dq_l, dq_new_l, strict=True)]

            # 5. record the tick (state at the tick, the acceleration that followed it) as one
            # row. Only the TCP position is needed now (by the watchdog); its velocity,
            # acceleration and orientation are only logged, and computed after the run.
            pin.forwardKinematics(model, data, q)
            tcp_l = pin.updateFramePlacement(model, data, tcp).translation.tolist()
            rec.write_tick(i, [*shaped_l, *shaped_vel_l, *shaped_acc_l, *tcp_l, *q_l, *dq_l,
                               *ddq_l, *q_ref_l, *dq_next_l, *tau_cmd_l, *tau_l, qp_us, tick_us])
            rec.phase[i], rec.qp_status[i], rec.shaping_limited[i] = phase, qp_status, limited
            rec.n = i + 1

            # 6. faults seen in the new state, and the end of the run.
            if not math.isfinite(sum(q_new_l) + sum(dq_new_l)):  # one test for any NaN/inf
                # Nothing can be braked from a non-finite state; keep the log finite.
                fault, rec.n = Fault("nan", f"non-finite joint state after tick {i}", i), i
                break
            if phase != STOP:
                detected = watchdog.check(tcp_l, shaped_l, q_new_l, dq_new_l)
                if detected is not None:
                    fault, phase = Fault(*detected, i), STOP
                    brake.start(q_new, dq_new, ddq_l)
                    q_next, dq_next_l = q_new, dq_new_l
            shaped_l, shaped_vel_l, shaped_acc_l = nxt_l, nxt_vel_l, nxt_acc_l
            if phase != STOP:
                shaped = np.array(shaped_l)
            q, dq, q_l, dq_l, ddq_prev = q_new, dq_new, q_new_l, dq_new_l, ddq_l
            q_ref, q_ref_l, dq_ref_l = q_next, q_next.tolist(), dq_next_l
            if ((phase == STOP and brake.done)
                    or (phase == FINISH and (shaper.at_rest or k >= k_finish_max))):
                hold_left -= 1
                if hold_left <= 0:
                    break
            if settings.gui:
                time.sleep(max(0.0, wall0 + (i + 1) * dt - time.perf_counter()))
    finally:
        # Also for a crashed run, so that its partial log is consistent.
        _complete_record(rec, setup, n_settle)
    # The timing includes the record's completion: it is part of the loop's cost.
    return fault, {"wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0}


def _complete_record(rec: RunRecorder, setup: RunSetup, n_settle: int) -> None:
    """Fill the fields that follow from the recorded ticks, after the run.

    Time; the plan reference (each tick's reference tick, its velocity and acceleration while
    tracking); the tracking error; the executed TCP velocity ``J q'``, acceleration
    ``J q'' + J' q'`` and orientation from the recorded ``q``, ``q'``, ``q''``; the
    orientation's quaternion and angle to the target. The kinematics take one Pinocchio pass
    per tick (nothing batches them over configurations), but in a tight loop those calls were
    measured at about half their cost inside the control loop, where the simulator, the QP and
    ruckig run in between.
    """
    n = rec.n
    if n == 0:
        return
    ref, robot = setup.reference, setup.robot
    k = np.arange(n) - n_settle  # reference tick (negative while settling)
    rec.t[:n] = k * ref.dt
    kr = np.clip(k, 0, ref.n_steps - 1)
    rec.ref_pos[:n] = ref.position[kr]
    track = rec.phase[:n] == TRACK
    rec.ref_vel[:n][track] = ref.velocity[kr[track]]
    rec.ref_acc[:n][track] = ref.acceleration[kr[track]]
    rec.tracking_error[:n] = np.linalg.norm(rec.tcp_pos[:n] - rec.ref_pos[:n], axis=1)
    model, data, tcp = robot.model, robot.data, robot.tcp_frame_id
    world = pin.LOCAL_WORLD_ALIGNED
    rotations = np.empty((n, 3, 3))
    velocity, acceleration = rec.tcp_vel, rec.tcp_acc
    for i, (q, dq, ddq) in enumerate(zip(rec.q[:n], rec.dq[:n], rec.ddq[:n], strict=True)):
        pin.forwardKinematics(model, data, q, dq, ddq)
        rotations[i] = pin.updateFramePlacement(model, data, tcp).rotation
        velocity[i] = pin.getFrameVelocity(model, data, tcp, world).linear
        acceleration[i] = pin.getFrameClassicalAcceleration(model, data, tcp, world).linear
    executed = Rotation.from_matrix(rotations)
    if setup.rotations is None:
        # Without a planned orientation the QP holds the starting one.
        target = Rotation.from_matrix(robot.fk(setup.q_start)[1])
    else:
        target = Rotation.from_matrix(setup.rotations[kr])
    rec.tcp_quat[:n] = executed.as_quat()
    rec.orientation_error[:n] = (target * executed.inv()).magnitude()


class _Watchdog:
    """Faults visible in the state a step reached (limits precomputed: it runs every tick)."""

    def __init__(self, lim, max_tracking_error_m: float) -> None:
        self.lim = lim
        self.max_error = max_tracking_error_m
        self.max_error_sq = max_tracking_error_m**2
        # Per joint (1 / (2 a_max), lower, upper) as Python floats: the check loops over them.
        self._joints = list(zip((0.5 / lim.a_max).tolist(),
                                (lim.q_min - _JOINT_LIMIT_TOL).tolist(),
                                (lim.q_max + _JOINT_LIMIT_TOL).tolist(), strict=True))

    def check(self, tcp_pos, shaped_pos, q, dq) -> tuple[str, str] | None:
        """``(kind, message)`` of a fault, or None.

        ``unreachable`` if the TCP is further than the threshold from the shaped reference;
        ``joint_limit`` if a joint cannot stop before its position limit even decelerating at
        its acceleration limit (it would stop at ``q + dq |dq| / (2 a_max)``).

        Parameters
        ----------
        tcp_pos, shaped_pos : sequence of float, shape (3,)
            Executed TCP and shaped reference positions (m); lists or arrays.
        q, dq : sequence of float, shape (7,)
            Joint positions (rad) and velocities (rad/s).
        """
        (x, y, z), (xr, yr, zr) = tcp_pos, shaped_pos
        ex, ey, ez = x - xr, y - yr, z - zr
        error_sq = ex * ex + ey * ey + ez * ez
        if error_sq > self.max_error_sq:
            return ("unreachable", f"tracking error {1e3 * math.sqrt(error_sq):.1f} mm exceeds "
                    f"{1e3 * self.max_error:.1f} mm: the target is out of reach")
        joints = zip(q, dq, self._joints, strict=True)
        for j, (qj, vj, (inv_two_a, lower, upper)) in enumerate(joints):
            stop = qj + vj * abs(vj) * inv_two_a
            if stop > upper or stop < lower:
                lim = self.lim
                return ("joint_limit", f"joint {j + 1} at {qj:.4f} rad moving {vj:.3f} rad/s "
                        f"cannot stop within its limits [{lim.q_min[j]:.4f}, "
                        f"{lim.q_max[j]:.4f}] rad")
        return None


def _as_fault(exc: Exception, i: int) -> Fault:
    if isinstance(exc, Fault):
        return exc
    if isinstance(exc, QPInfeasibleError):
        kind = "qp_infeasible"
    elif isinstance(exc, QPError):
        kind = "qp_error"
    elif isinstance(exc, ShapingError):
        kind = "shaping_error"
    elif isinstance(exc, InvalidConfigurationError):
        kind = "nan"
    else:
        kind = "unreachable"
    return Fault(kind, f"{type(exc).__name__}: {exc}", i)


def _prepare(plan: Plan, settings: ExecutorSettings, robot: PandaModel) -> RunSetup:
    """Start configuration, limits, time scaling and the reference on the control grid."""
    lim = robot.limits
    cartesian = CartesianLimits(
        lim.cartesian_v_max if settings.cartesian_v_max is None else settings.cartesian_v_max,
        lim.cartesian_a_max if settings.cartesian_a_max is None else settings.cartesian_a_max,
        lim.cartesian_j_max if settings.cartesian_j_max is None else settings.cartesian_j_max,
    )
    r0 = (None if plan.orientation is None
          else Rotation.from_quat(plan.orientation[0]).as_matrix())
    try:
        q_start = robot.ik(plan.position[0], r0)
    except UnreachableTargetError as exc:
        raise Fault("unreachable", f"the plan's first point {plan.position[0]} m is out of "
                     f"reach: {exc}", 0) from exc
    ratios = {}
    unreachable_at = None
    if settings.time_scaling:
        ratios.update(cartesian_ratios(plan.sample(settings.rate_hz), cartesian))
        if settings.joint_time_scaling:
            path = resolve_joint_path(plan, robot, q_start, robot.fk(q_start)[1])
            ratios.update(joint_ratios(path, lim.v_max, lim.a_max, lim.j_max))
            unreachable_at = path.unreachable_at
            if unreachable_at is not None:
                logger.warning("%s: IK finds no configuration from t = %.3f s of the plan on; "
                               "the run will stop there", plan.source, unreachable_at)
    scaling = time_scaling(ratios, settings.time_scaling_margin)
    if scaling.factor > 1.0:
        logger.warning("%s: %s", plan.source, scaling.describe())
    reference = plan.sample(settings.rate_hz, scaling.factor)
    rotations = omega = None
    if reference.orientation is not None:
        rot = Rotation.from_quat(reference.orientation)
        rotations = rot.as_matrix()
        # Base-frame rotation over each period, as the QP's held command needs (0 at the end).
        omega = np.zeros((reference.n_steps, 3))
        omega[:-1] = (rot[1:] * rot[:-1].inv()).as_rotvec() / reference.dt
    unreachable_tick = (None if unreachable_at is None
                        else int(np.ceil(unreachable_at * scaling.factor / reference.dt)))
    return RunSetup(robot, reference, rotations, omega, q_start, cartesian, scaling,
                  unreachable_at, unreachable_tick)


def _capacity(n_ref: int, settings: ExecutorSettings) -> int:
    extra = settings.settle_s + max(settings.finish_s, settings.stop_s) + 2 * _HOLD_S
    return n_ref + int(np.ceil(extra * settings.rate_hz)) + 2


def _conclude(plan: Plan, settings: ExecutorSettings, setup: RunSetup | None, log: RunLog,
              fault: Fault | None, extra: dict, out: Path | None) -> ExecutionResult:
    summary = _summary(plan, settings, setup, log, fault, extra)
    if out is not None:
        plots = None
        if settings.plots and setup is not None and len(log) > 0:
            from executor.plots import write_plots

            def plots(folder: Path) -> None:
                write_plots(folder, log, summary, setup.robot.limits)

        finish_run_folder(out, log, summary, plots)
    if fault is not None:
        logger.warning("%s: stopped on %s: %s", plan.source, fault.kind, fault.message)
    return ExecutionResult(summary, log, plan, None if setup is None else setup.reference, out)


def _summary(plan: Plan, settings: ExecutorSettings, setup: RunSetup | None, log: RunLog,
             fault: Fault | None, extra: dict) -> dict:
    """The metrics of summary.json, all plain floats/ints/strings (no NaN)."""
    dt = 1.0 / settings.rate_hz
    track = log.phase_mask("track")
    err = log["tracking_error"][track]
    n = len(log)
    summary: dict[str, Any] = {
        "status": "ok" if fault is None else fault.kind,
        "complete": True,
        "message": "" if fault is None else fault.message,
        "plan": {"source": plan.source, "n_points": plan.n_points,
                 "duration_s": plan.duration, "oriented": plan.orientation is not None},
        "rate_hz": settings.rate_hz, "solver": settings.solver, "seed": settings.seed,
        "n_ticks": n,
        # Everything needed to re-run or render the run (scene included).
        "settings": settings.as_dict(),
    }
    if fault is not None:
        summary["fault"] = {"kind": fault.kind, "tick": int(fault.tick),
                            "t_s": float(log["t"][fault.tick]) if fault.tick < n else None,
                            "message": fault.message}
    if setup is None:
        # The arm never moved: nothing was tracked or timed, no limit could be exceeded.
        summary.update({key: None for key in (
            "tracking_rms_mm", "tracking_max_mm", "planned_msa", "executed_msa",
            "tick_us_median", "tick_us_p99", "real_time_factor")})
        summary.update({"time_scaling": 1.0, "joint_acc_peak_ratio": 0.0,
                        "torque_peak_ratio": 0.0, "n_limit_violations": 0})
        return summary
    lim = setup.robot.limits
    scaling = setup.scaling
    violations = limit_violations(log, lim, setup.cartesian)
    stop = log.phase_mask("stop")
    wall, cpu = extra.pop("wall_s", 0.0), extra.pop("cpu_s", 0.0)
    summary.update({
        "time_scaling": scaling.factor,
        "time_scaling_binding": scaling.binding,
        "time_scaling_ratios": scaling.ratios,
        "time_scaling_note": scaling.describe(),
        "ik_unreachable_at_s": setup.unreachable_at_s,
        "tracked_s": float(np.count_nonzero(track) * dt),
        "tracking_rms_mm": float(1e3 * np.sqrt(np.mean(err**2))) if err.size else None,
        "tracking_max_mm": float(1e3 * err.max()) if err.size else None,
        "orientation_rms_deg": float(np.degrees(np.sqrt(np.mean(
            log["orientation_error"][track] ** 2)))) if err.size else None,
        "orientation_max_deg": float(np.degrees(log["orientation_error"][track].max()))
        if err.size else None,
        "shaping_max_deviation_mm": float(1e3 * np.linalg.norm(
            log["shaped_pos"][track] - log["ref_pos"][track], axis=1).max()) if err.size
        else None,
        "planned_msa": mean_squared_acceleration(log["ref_acc"][track]),
        "shaped_msa": mean_squared_acceleration(log["shaped_acc"][track]),
        "executed_msa": mean_squared_acceleration(log["tcp_acc"][track]),
        "joint_vel_peak_ratio": _peak_ratio(log["dq"], lim.v_max),
        "joint_acc_peak_ratio": _peak_ratio(log["ddq"], lim.a_max),
        "torque_peak_ratio": _peak_ratio(log["tau"], lim.tau_max),
        "torque_demand_peak_ratio": _peak_ratio(log["tau_cmd"], lim.tau_max),
        "n_torque_saturated_ticks": int(np.count_nonzero(
            (np.abs(log["tau_cmd"]) > lim.tau_max).any(axis=1))),
        "n_limit_violations": int(sum(violations.values())),
        "limit_violations": violations,
        "stop_s": float(np.count_nonzero(stop) * dt),
        "stop_joint_acc_peak_ratio": _peak_ratio(log["ddq"][stop], lim.a_max),
        "final_joint_speed_max": float(np.abs(log["dq"][-1]).max()) if n else 0.0,
        "tick_us_median": float(np.median(log["tick_us"])) if n else None,
        "tick_us_p99": float(np.percentile(log["tick_us"], 99)) if n else None,
        "qp_solve_us_median": float(np.median(log["qp_solve_us"][log["qp_status"] == QP_OK]))
        if np.any(log["qp_status"] == QP_OK) else None,
        "sim_time_s": n * dt,
        "wall_time_s": wall,
        "real_time_factor": n * dt / wall if wall > 0 else None,
        # CPU time is immune to other processes preempting this one on a shared machine.
        "cpu_time_s": cpu,
        "real_time_factor_cpu": n * dt / cpu if cpu > 0 else None,
        **extra,
    })
    return summary


def _peak_ratio(values: np.ndarray, limit: np.ndarray) -> float:
    return float((np.abs(values) / limit).max()) if values.size else 0.0


def _write_crashed(out: Path, rec: RunRecorder, settings: ExecutorSettings,
                   exc: BaseException) -> None:
    """Leave a crashed run's folder readable and marked incomplete."""
    try:
        finish_run_folder(out, rec.log(), {"status": "crashed", "complete": False,
                                           "message": f"{type(exc).__name__}: {exc}",
                                           "n_ticks": rec.n, "settings": settings.as_dict()})
    except Exception:  # the original exception matters more than a failed post-mortem
        write_json(out / "summary.json", {"status": "crashed", "complete": False,
                                          "message": f"{type(exc).__name__}: {exc}"})


__all__ = ["FAULTS", "ExecutionResult", "ExecutorSettings", "Fault", "RunSetup", "execute",
           "run_control_loop"]
