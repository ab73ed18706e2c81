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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from controllers.diffik import DiffIKController
from controllers.errors import ControllerError
from controllers.panda import PandaModel
from controllers.settings import IKSettings
from executor.brake import JointBrake
from executor.errors import PlanError, SettingsError, ShapingError, SimulationError
from executor.faults import Fault, Watchdog, as_fault
from executor.plan import Plan, SampledPlan
from executor.prepare import RunSetup, prepare_run
from executor.record import complete_record
from executor.runlog import (
    FINISH,
    QP_FAILED,
    QP_INFEASIBLE,
    QP_NOT_RUN,
    QP_OK,
    SETTLE,
    STOP,
    TRACK,
    RunLog,
    RunRecorder,
    finish_run_folder,
    start_run_folder,
    write_json,
)
from executor.settings import ExecutorSettings
from executor.shaping import CartesianShaper
from executor.sim import PandaSim
from executor.summary import summarize

logger = logging.getLogger(__name__)

# Time the final pose is held after coming to rest, at the end of finish and of stop (s).
_HOLD_S = 0.1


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
        """"ok" or the fault's name (one of :data:`executor.faults.FAULTS`)."""
        return self.summary["status"]

    @property
    def ok(self) -> bool:
        """True if the plan was executed to its end without a fault."""
        return self.status == "ok"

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
            setup = prepare_run(plan, settings, robot)
        except Fault as fault:
            # The plan's first point is out of reach: the arm is never moved.
            return _conclude(plan, settings, None, recorder.log(), fault, {}, out)
        if setup.unreachable_at_s is not None:
            logger.warning("%s: IK finds no configuration from t = %.3f s of the plan on; "
                           "the run will stop there", plan.source, setup.unreachable_at_s)
        if setup.scaling.factor > 1.0:
            logger.warning("%s: %s", plan.source, setup.scaling.describe())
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
    watchdog = Watchdog(lim, settings.max_tracking_error_m)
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
                    fault = as_fault(exc, i)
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
        complete_record(rec, setup, n_settle)
    # The timing includes the record's completion: it is part of the loop's cost.
    return fault, {"wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0}


def _capacity(n_ref: int, settings: ExecutorSettings) -> int:
    extra = settings.settle_s + max(settings.finish_s, settings.stop_s) + 2 * _HOLD_S
    return n_ref + int(np.ceil(extra * settings.rate_hz)) + 2


def _conclude(plan: Plan, settings: ExecutorSettings, setup: RunSetup | None, log: RunLog,
              fault: Fault | None, extra: dict, out: Path | None) -> ExecutionResult:
    summary = summarize(plan, settings, setup, log, fault, extra)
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


__all__ = ["ExecutionResult", "execute", "run_control_loop"]
