"""The control loop as named steps: reference -> QP -> computed torque -> step -> record -> faults.

:func:`run_control_loop` reads top to bottom, one concept per line; each step is a method of
:class:`ControlLoop` and the state carried from tick to tick is one :class:`TickState`. One run
has four phases:

``settle``
    The arm is placed at the IK solution of the plan's first point and held there under
    control, so gravity and the controller's transients are gone before the plan starts.
``track``
    Every tick: the shaper advances the Cartesian reference (ruckig), the differential-IK QP
    turns it into a joint velocity command, computed torque tracks the resulting joint
    reference within the joint limits, the plant steps, the tick is recorded, the new state is
    estimated and checked. The chain shaper -> QP never sees the arm's state, so it is computed
    a batch of ticks ahead (:mod:`executor.reference_batched`), with the same calls.
``finish``
    After the plan's last point the shaped reference comes to rest there, then is held briefly.
``stop``
    On a fault (or SIGINT/SIGTERM) the Cartesian chain is abandoned and the joints are braked
    to rest (:class:`executor.brake.JointBrake`), then held.

The QP works at its own joint reference ``q_ref`` (it integrates its command), so it produces a
smooth joint reference whatever the tracking error or the measurement noise; computed torque
(:class:`executor.joint_control.JointTorqueControl`) closes the loop on the state the controller
knows (:mod:`executor.sensing`). Vectors of 3 and 7 are carried as lists of Python floats: at
that size the numpy calls of an expression cost more than its arithmetic, and element by element
these are the same IEEE operations. Arrays are made only where Pinocchio and the QP take them.
What is only logged (time, plan reference, executed accelerations and TCP motion, tracking
error) is computed from the recorded rows, a chunk at a time (:mod:`executor.record`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from controllers.diffik import DiffIKController
from controllers.errors import ControllerError
from executor.brake import BRAKE_FLOOR, BRAKE_FRACTION, JointBrake
from executor.deficit_sensing import DeficitSensing
from executor.errors import ShapingError, SimulationError
from executor.faults import CollisionGuard, Fault, Watchdog, as_fault
from executor.interrupt import Interrupt

# The per-tick fast path, tested equal to the plain class (docs/design.md, "Cost").
from executor.joint_control_fused import FusedJointTorqueControl as JointTorqueControl
from executor.noise_margin import estimator_noise_std, noise_margins
from executor.plant import Plant
from executor.plants import controller_friction, controller_observer, controller_rate_limit
from executor.prepare import HOLD_S, RunSetup
from executor.record import complete_rows
from executor.reference_batched import BATCH_TICKS
from executor.reference_pipelined import make_reference
from executor.runlog import (
    FINISH,
    QP_FAILED,
    QP_INFEASIBLE,
    QP_NOT_RUN,
    QP_OK,
    SETTLE,
    STOP,
    TRACK,
    LogParts,
    RunRecorder,
)
from executor.sensing import DeficitKalmanFilter, IdealSensing, StateEstimator
from executor.settings import ExecutorSettings
from executor.shaping import CartesianShaper
from executor.tcp_motion import tcp_motion

#: Completed rows are written to the run folder's ``log.parts/`` every this many ticks.
CHUNK_TICKS = 4096
#: Ticks of the chain shaper -> QP computed at once (executor.reference_batched); 0: per tick.
REFERENCE_BATCH_TICKS = BATCH_TICKS
_ZERO3 = (0.0, 0.0, 0.0)
_QP_STATUS = {"qp_infeasible": QP_INFEASIBLE, "qp_error": QP_FAILED}
_array = np.array
# The chain and every frame in one call: in the loop cheaper than the chain, then the TCP frame
# (one Pinocchio call, no placement object; bench/loop_parts_bench.py), the same placement.
_frames_forward_kinematics = pin.framesForwardKinematics


@dataclass(slots=True)
class TickState:
    """What the loop carries from one tick to the next (7-vectors as lists of floats).

    Attributes
    ----------
    i : int
        Control tick; ``k = i - n_settle`` is the reference tick (negative while settling).
    phase : int
        One of the codes of :data:`executor.runlog.PHASES`.
    q, dq : list of float
        The joint state the controller knows (rad, rad/s): the estimate.
    q_true, dq_true : list of float
        The plant's joint state (rad, rad/s): what the arm does.
    q_ref, dq_ref : list of float
        The joint reference at this tick (rad, rad/s).
    u : list of float
        The acceleration commanded at the last tick (rad/s^2).
    shaped : tuple of list of float
        Shaped TCP position, velocity, acceleration at this tick (m, m/s, m/s^2).
    fault : Fault or None
        What stopped the arm.
    """

    i: int
    k: int
    phase: int
    q: list
    dq: list
    q_true: list
    dq_true: list
    q_ref: list
    dq_ref: list
    u: list
    shaped: tuple
    tau_cmd: list = field(default_factory=list)
    qp_status: int = QP_NOT_RUN
    qp_us: float = 0.0
    tick_us: float = 0.0
    shaping_limited: bool = False
    command_limited: bool = False
    fault: Fault | None = None
    hold_left: int = 0


class LoopEnded(Exception):  # noqa: N818 (control flow, not an error)
    """Raised by a step after which no tick can follow (a non-finite state, a dead simulator)."""


class ControlLoop:
    """The components of one run and the steps of a tick (see :func:`run_control_loop`).

    Parameters
    ----------
    setup : RunSetup
        Reference, start configuration and limits.
    plant : Plant
    estimator : StateEstimator
    controller : DiffIKController
        Any of the controllers' classes (the executor runs the fused one).
    shaper : CartesianShaper
    recorder : RunRecorder
    settings : ExecutorSettings
    interrupt : Interrupt, optional
        Checked at the end of every tick.
    parts : LogParts, optional
        Where completed rows are written during the run.
    """

    def __init__(self, setup: RunSetup, plant: Plant, estimator: StateEstimator,
                 controller: DiffIKController, shaper: CartesianShaper, recorder: RunRecorder,
                 settings: ExecutorSettings, interrupt: Interrupt | None = None,
                 parts: LogParts | None = None) -> None:
        robot, lim = setup.robot, setup.robot.limits
        self.setup, self.plant, self.estimator = setup, plant, estimator
        self.controller, self.shaper, self.recorder = controller, shaper, recorder
        self.settings, self.interrupt, self.parts = settings, interrupt, parts
        self.dt = dt = setup.reference.dt
        observer = controller_observer(settings, robot, dt)
        # The observer's noise passes outside the clip: the box is narrowed by its bound
        # (0 without noise or without an observer; docs/design.md, "With encoder noise").
        margins = (0.0, 0.0) if observer is None else noise_margins(
            settings.measurement_noise_std, getattr(estimator, "gain", None),
            observer.time_constant, dt)
        self.joints = JointTorqueControl(robot, settings.kp, settings.kd, dt,
                                         controller_friction(settings),
                                         controller_rate_limit(settings), observer, *margins)
        # Under noise on the realistic plant the filter has the deficit and the friction law
        # in its model (docs/design.md, "Executor: brake").
        self._deficit, self._applied = None, None
        self._ideal = type(estimator) is IdealSensing
        if observer is not None and isinstance(estimator, DeficitKalmanFilter):
            self._deficit = DeficitSensing(estimator, observer, robot.model, robot.data)
        # With an observer the braking box narrows by its compensation, down to BRAKE_FLOOR:
        # the brake checks that a stop that slow stays inside (docs/design.md, "Executor:
        # brake").
        self.brake = JointBrake(lim.q_min, lim.q_max, lim.a_max, lim.j_max, dt,
                                None if observer is None else BRAKE_FLOOR)
        self.watchdog = Watchdog(lim, settings.max_tracking_error_m, dt, BRAKE_FRACTION,
                                 *estimator_noise_std(estimator, dt))  # trips on the worst state
        self._model, self._data = robot.model, robot.data
        # A view of the TCP placement's translation in the model's data, made once (making
        # it costs more than the frame update that fills it).
        self._tcp_position = robot.data.oMf[robot.tcp_frame_id].translation
        self._motion = tcp_motion(robot)  # the record's TCP kinematics, a chunk at a time
        self.collisions = (CollisionGuard(lim, dt, BRAKE_FRACTION) if plant.touchable
                           else None)
        self._p0 = setup.reference.position[0].tolist()
        self._n_ref = setup.reference.n_steps
        self._k_finish_max = self._n_ref + int(round(settings.finish_s / dt))
        self._n_hold = int(round(HOLD_S / dt))
        self.fault: Fault | None = None
        self.wall_s = self.cpu_s = 0.0
        self._wall0, self._cpu0 = time.perf_counter(), time.process_time()
        self._t_tick = self._wall0
        # The chain shaper -> QP is open loop: computed a batch of ticks ahead, in a worker
        # process where it is safe (0: per tick; executor.reference_pipelined).
        self.chain = make_reference(setup, shaper, controller, recorder.capacity, settings,
                                    REFERENCE_BATCH_TICKS)

    # -- the steps of a tick ---------------------------------------------------------------------

    def start(self) -> TickState:
        """Place the arm at the start configuration, at rest; the state of tick 0."""
        q0 = self.setup.q_start.tolist()
        self.plant.reset(q0)
        self.controller.reset(self.setup.q_start)
        self.chain.reset(q0)
        self.joints.reset()
        q_true, dq_true = self.plant.state()
        q, dq = self.estimator.reset(q_true, dq_true)
        self._wall0, self._cpu0 = time.perf_counter(), time.process_time()
        return TickState(0, -self.setup.n_settle, SETTLE, q, dq, q_true, dq_true, q0,
                         [0.0] * len(q0), self.joints.u, (self._p0, _ZERO3, _ZERO3),
                         hold_left=self._n_hold)

    def phase(self, state: TickState, i: int) -> None:
        """Settle until the plan's t = 0, track until its end, then finish (stop is sticky)."""
        state.i, state.k = i, i - self.setup.n_settle
        if state.phase == SETTLE and state.k >= 0:
            state.phase = TRACK
        if state.phase == TRACK and state.k >= self._n_ref:
            state.phase = FINISH

    def reference(self, state: TickState) -> tuple:
        """The shaped TCP target of the next tick: ``(position, velocity, acceleration)``.

        Held while settling and braking; ruckig's next state while tracking and finishing.
        """
        self._t_tick = time.perf_counter()
        state.qp_status, state.qp_us, state.shaping_limited = QP_NOT_RUN, 0.0, False
        if state.phase != STOP:
            try:
                target, state.shaping_limited = self.chain.target(state.i, state.k, state.phase)
                return target
            except (Fault, ShapingError) as exc:
                self.stop(state, as_fault(exc, state.i))
        return state.shaped[0], _ZERO3, _ZERO3

    def joint_reference(self, state: TickState, target: tuple) -> tuple[list, list]:
        """The joint reference of the next tick ``(q_next, dq_next)``: the QP's, or the brake's.

        ``tick_us`` is the time of the tick's shaping and QP (where they ran: in their batch),
        or of its brake step.
        """
        if state.phase != STOP:
            try:
                q_next, dq, state.qp_us = self.chain.command(state.k, state.phase, state.q_ref,
                                                             state.shaped[0], target[0])
                state.qp_status, state.tick_us = QP_OK, self.chain.tick_us
                return q_next, dq
            except (ControllerError, ShapingError) as exc:
                fault = as_fault(exc, state.i)
                state.qp_status = _QP_STATUS.get(fault.kind, QP_NOT_RUN)
                self.stop(state, fault)
        # Braking: the reference comes from the planned stop, this tick's included.
        state.q_ref, state.dq_ref, dq_next = self.brake.step()
        state.tick_us = 1e6 * (time.perf_counter() - self._t_tick)
        return state.q_ref, dq_next

    def computed_torque(self, state: TickState, command: tuple[list, list]) -> list[float]:
        """``tau = RNEA(q, dq, u)`` for the acceleration ``u`` within the joint limits (clipped)."""
        state.u, state.tau_cmd, tau, state.command_limited = self.joints.command(
            state.q, state.dq, state.q_ref, state.dq_ref, command[1])
        return tau

    def step(self, state: TickState, tau: list[float]) -> list[float]:
        """One plant step; the torques that acted."""
        try:
            self._applied = applied = self.plant.step(tau)
            return applied
        except SimulationError as exc:
            self.fault = Fault("simulation_error", str(exc), state.i)
            self.recorder.final_dq = state.dq_true
            raise LoopEnded from exc

    def record(self, state: TickState, target: tuple, command: tuple[list, list],
               applied: list[float]) -> None:
        """One row: the tick's state, reference and commands (derived fields come later)."""
        rec, i = self.recorder, state.i
        pos, vel, acc = state.shaped
        # RunRecorder.write_row's packing, without its frame (i < capacity: the loop's range).
        rec.pack_row(rec.row_block, i * rec.row_size, *pos, *vel, *acc, *state.q_true,
                     *state.dq_true, *state.q, *state.dq, *state.q_ref, *command[1], *state.u,
                     *state.tau_cmd, *applied, state.qp_us, state.tick_us, state.phase,
                     state.qp_status, state.shaping_limited, state.command_limited)
        rec.n = i + 1
        if self.parts is not None and rec.n - rec.n_completed > CHUNK_TICKS:
            start = rec.n_completed
            complete_rows(rec, self.setup, self.setup.n_settle, rec.n - 1, self._motion)
            self.parts.write(rec.log(start, rec.n_completed))

    def sense(self, state: TickState) -> None:
        """The plant's new state and the controller's estimate of it."""
        q_true, dq_true = self.plant.state()
        if not math.isfinite(sum(q_true) + sum(dq_true)):  # one test for any NaN/inf
            # Nothing can be braked from a non-finite state; the log ends before it.
            self.fault = Fault("nan", f"non-finite joint state after tick {state.i}", state.i)
            self.recorder.n, self.recorder.final_dq = state.i, state.dq_true
            raise LoopEnded
        state.q_true, state.dq_true = q_true, dq_true
        if self._ideal:  # what IdealSensing.observe returns, without the call
            state.q, state.dq = q_true, dq_true
        elif self._deficit is None:
            state.q, state.dq = self.estimator.observe(q_true, dq_true, self.joints.sent)
        else:
            state.q, state.dq = self._deficit.observe(q_true, dq_true, self._applied,
                                                      self.joints.sent)

    def faults(self, state: TickState, target: tuple) -> None:
        """Stop the arm on what the new state shows: watchdog, contacts, a signal."""
        if state.phase == STOP:
            return
        _frames_forward_kinematics(self._model, self._data, _array(state.q))
        tcp = self._tcp_position.tolist()
        detected = self.watchdog.check(tcp, target[0], state.q, state.dq)
        if detected is None and self.collisions is not None:
            detected = self.collisions.check(self.plant, state.dq)
        if detected is not None:
            self.stop(state, Fault(detected[0], detected[1], state.i, detected[2]))
        elif self.interrupt is not None and self.interrupt.requested:
            self.stop(state, Fault("interrupted", f"{self.interrupt.signal_name} received: "
                                   "braking to rest", state.i))

    def advance(self, state: TickState, target: tuple, command: tuple[list, list]) -> None:
        """The next tick's shaped reference and joint reference."""
        state.shaped = target
        if state.phase != STOP:
            state.q_ref, state.dq_ref = command

    def finished(self, state: TickState) -> bool:
        """Whether the run is over: at rest after finishing or braking, and held briefly."""
        if self.settings.gui:
            time.sleep(max(0.0, self._wall0 + (state.i + 1) * self.dt - time.perf_counter()))
        if ((state.phase == STOP and self.brake.done)
                or (state.phase == FINISH and (self.chain.at_rest
                                               or state.k >= self._k_finish_max))):
            state.hold_left -= 1
            return state.hold_left <= 0
        return False

    # -- around the steps ------------------------------------------------------------------------

    def stop(self, state: TickState, fault: Fault) -> None:
        """Abandon the Cartesian chain: brake from the known state and the last command."""
        self.fault, state.fault, state.phase = fault, fault, STOP
        self.chain.discard()  # the ticks computed ahead are dropped
        self.brake.start(state.q, state.dq, state.u)
        self.joints.braking(self.brake.fraction)

    def close(self, state: TickState | None) -> None:
        """Complete the record (also after a crash, so that its partial log is consistent) and
        take the loop's time: the record's completion is part of its cost."""
        rec = self.recorder
        self.chain.discard()  # the counters as of the last tick run
        if rec.final_dq is None and state is not None:
            rec.final_dq = state.dq_true
        complete_rows(rec, self.setup, self.setup.n_settle, rec.n, self._motion)
        self.wall_s = time.perf_counter() - self._wall0
        self.cpu_s = time.process_time() - self._cpu0


def run_control_loop(loop: ControlLoop) -> Fault | None:
    """Run ticks until the plan is executed and the arm at rest, or a fault stopped it.

    Returns
    -------
    Fault or None
        What stopped the arm, None if the plan ran to its end.
    """
    state = None
    try:
        state = loop.start()
        for i in range(loop.recorder.capacity):
            loop.phase(state, i)                          # settle, track, finish or stop
            target = loop.reference(state)                # the shaped TCP target (ruckig)
            command = loop.joint_reference(state, target)  # the QP's joint reference (or brake)
            tau = loop.computed_torque(state, command)    # within the joint limits
            applied = loop.step(state, tau)               # one plant step
            loop.record(state, target, command, applied)  # one log row
            loop.sense(state)                             # the new state, as estimated
            loop.faults(state, target)                    # watchdog, contacts, signals
            loop.advance(state, target, command)
            if loop.finished(state):
                break
    except LoopEnded:
        pass
    finally:
        loop.close(state)
    return loop.fault


__all__ = ["CHUNK_TICKS", "ControlLoop", "LoopEnded", "TickState", "run_control_loop"]
