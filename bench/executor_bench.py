"""Benchmark of the executor's closed loop at 1 kHz against a bare simulator and a pink loop.

Measured in one process, in alternating rounds so that the machine's load hits all alike;
wall-clock figures with their CPU-time twins (``*_cpu``), which preemption does not inflate:

- the baseline: the bare simulator (``PandaSim.step`` + ``PandaSim.state``: PyBullet's torque
  command, step and joint readout, what the loop pays for the plant) holding the arm under
  gravity-compensating torques;
- ours: :func:`executor.execute` on the shipped circle (9 s of plan, 9.4 s simulated) without a
  run folder, recording and its completion included: real-time factor (simulated / wall time)
  and the loop tick against the bare step;
- the pink loop: what a user would write with pink on the same plan, the same PyBullet Panda
  under the same computed torque, the same ruckig shaping (:class:`executor.CartesianShaper`):
  ``pink.solve_ik`` (DAQP) with a frame task on the TCP, a posture task, configuration and
  velocity limits, no logging; its real-time factor against ours;
- the same run of ours end to end once (setup, time scaling, loop, ``log.parquet`` and
  ``summary.json`` written; no plots);
- ours on the realistic plant (``plant="panda"``, its preset's gains): the loop tick against
  the ideal plant's (``panda_vs_ideal_tick_ratio``);
- the plant's step alone (``plant_step_us``, CPU time of a step plus readout under the
  gravity-holding torque, alternating rounds): the ideal plant, the panda plant's plain
  implementation (:class:`~executor.plant_panda.PandaPlant`) and its fused step
  (:class:`~executor.plant_fused.FusedPandaPlant`, the preset's);
- one joint-control command alone (``joint_command_us``, CPU time, alternating rounds) on each
  preset's controller, the plain class (:class:`~executor.joint_control.JointTorqueControl`)
  and the loop's fast path (:class:`~executor.joint_control_fused.FusedJointTorqueControl`);
- the chain shaper -> QP in a worker process (``reference: "pipelined"``,
  :class:`~executor.reference_pipelined.PipelinedReference`): ``loop_tick_us``, ``*_cpu_us``
  are the loop process's, without it; the worker's CPU per tick and both together
  (``loop_tick_cpu_total_us``) are the work done: the parallel saving is not less work;
- the split of our tick, on each plant, from one more run (the chain in the loop's process:
  timers count in their process) whose plant, controller, shaper and joint control are wrapped
  in timers: plant (step and readout), QP (:meth:`~controllers.FusedDiffIKController.command`),
  ruckig (the shaper's updates, which :class:`~executor.shaping_batched.BatchedShaper` runs a
  batch of ticks ahead; the chain shaper -> QP runs a batch ahead too,
  :class:`~executor.reference_batched.BatchedReference`, so both figures are their calls' time
  where they ran, ticks computed ahead and not used included), joint control (the loop's
  class; of it, the disturbance observer's estimate with the mass matrix of its bound, timed on
  the plain class only: ``null`` for the fast path, which runs it inline, see
  ``--joint-control plain``; and the torque-limit QP of the ticks that need it) and the rest
  (kinematics for the watchdog, recording, estimation, bookkeeping and the record's
  completion), in µs of process CPU time per tick (means, so that they add up to the run's CPU
  time: on the shared machine wall-clock parts mostly measure preemption). Each timed call adds
  the cost of two ``process_time`` readings (about 2.4 µs each on the shared machine) to its
  part; the headline ticks come from untimed runs.

Targets: ours >= 1.8 x the pink loop's real-time factor; our tick <= 4.5 x the bare step; a
real-time factor of at least 12 (a quiet-machine number: ``load_average`` is reported); the
panda plant's tick <= 1.15 x the ideal plant's.

Usage: ``python bench/executor_bench.py [--runs N] [--joint-control plain|fused] [--reference
pipelined|batched|per-tick]`` (for before/after rounds: ``plain``, every loop runs the plain
joint control; ``batched``, the chain shaper -> QP a batch ahead in the loop's process,
:class:`~executor.reference_batched.BatchedReference`; ``per-tick``, one tick at a time.)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import executor.execution as execution_module  # noqa: E402
import executor.loop as loop_module  # noqa: E402
from bench.joint_control_bench import joint_command_us  # noqa: E402
from controllers.diffik_fused import FusedDiffIKController  # noqa: E402
from controllers.panda import PandaModel  # noqa: E402
from executor import CartesianShaper, ExecutorSettings, execute, load_plan  # noqa: E402
from executor.disturbance import AccelerationObserver  # noqa: E402
from executor.joint_control import JointTorqueControl  # noqa: E402
from executor.plant_fused import FusedPandaPlant  # noqa: E402
from executor.plant_panda import PandaPlant  # noqa: E402
from executor.plants import make_plant, panda_plant  # noqa: E402
from executor.prepare import cartesian_limits, prepare_run  # noqa: E402
from executor.sim import PandaSim  # noqa: E402

TARGET_RTF = 12.0
TARGET_VS_PINK = 1.8
TARGET_TICK_VS_STEP = 4.5
#: The realistic plant (friction, delay, rate limit) may cost at most 15 % more per tick.
TARGET_PANDA_VS_IDEAL = 1.15
PLAN = Path(__file__).resolve().parents[1] / "plans" / "circle.csv"
CAVEAT = ("Shared machine: absolute times grow with its load (see load_average); the ratios to "
          "the bare simulator step and to the pink loop of the same run are the comparable "
          "numbers. The 12x target is meant for a quiet machine. Reference 'pipelined': the "
          "chain shaper -> QP runs on a second core, left out of loop_tick_us and "
          "loop_tick_cpu_us; loop_tick_cpu_total_us (loop + worker) is the work done.")


def bare_sim_step_us(robot: PandaModel, n_steps: int = 3000) -> float:
    """Median time of one simulator step plus joint readout, gravity-compensated (µs)."""
    with PandaSim(robot.urdf_path, robot.joint_names) as sim:
        sim.reset(robot.q_neutral)
        hold = robot.inverse_dynamics(robot.q_neutral, np.zeros(robot.nq),
                                      np.zeros(robot.nq)).tolist()
        times = np.empty(n_steps)
        for i in range(n_steps):
            t0 = time.perf_counter()
            sim.step(hold)
            sim.state()
            times[i] = time.perf_counter() - t0
    return float(1e6 * np.median(times))


def pink_loop(plan, settings: ExecutorSettings, robot: PandaModel) -> dict:
    """The loop a user would write with pink (see the module docstring); its timing and
    tracking. The reference (time scaling included) is prepared as ours is, outside the loop."""
    import pink
    import pinocchio as pin
    from pink.limits import ConfigurationLimit, VelocityLimit
    from pink.tasks import FrameTask, PostureTask

    setup = prepare_run(plan, settings, robot)
    ik = settings.ik_settings()
    dt = settings.dt
    model = robot.model.copy()
    model.velocityLimit = robot.limits.v_max.copy()
    data = model.createData()
    q0 = setup.q_start.copy()
    conf = pink.Configuration(model, data, q0)
    # pink's costs weigh the residual before squaring, and its gains are per step (x dt).
    frame = FrameTask(robot.tcp_frame, position_cost=1.0,
                      orientation_cost=float(np.sqrt(ik.orientation_weight)),
                      gain=ik.position_gain * dt)
    posture = PostureTask(cost=float(np.sqrt(ik.posture_weight)), gain=ik.posture_gain * dt)
    posture.set_target(q0)
    rotation = conf.get_transform_frame_to_world(robot.tcp_frame).rotation.copy()
    limits = [ConfigurationLimit(model), VelocityLimit(model)]
    shaper = CartesianShaper(setup.reference, cartesian_limits(settings, robot),
                             settings.junction_fraction)
    kp, kd = settings.kp, settings.kd
    tau_max = robot.limits.tau_max
    n_settle, n_ref = setup.n_settle, setup.reference.n_steps
    n_ticks = n_settle + n_ref + int(round(0.4 / dt))
    errors = []
    with PandaSim(robot.urdf_path, robot.joint_names, settings.rate_hz) as sim:
        sim.reset(q0)
        q, dq = sim.read()
        q_ref, dq_ref = q0.copy(), np.zeros(robot.nq)
        shaped = setup.reference.position[0].copy()
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for i in range(n_ticks):
            k = i - n_settle
            nxt = shaped if k < 0 else np.array(shaper.advance(k + 1)[0])
            conf.update(q_ref)
            frame.set_target(pin.SE3(rotation, shaped))
            v = pink.solve_ik(conf, [frame, posture], dt, solver="daqp", damping=ik.damping,
                              limits=limits)
            q_next = q_ref + v * dt
            ddq = (v - dq_ref) / dt + kp * (q_ref - q) + kd * (dq_ref - dq)
            tau = np.clip(pin.rnea(robot.model, robot.data, q, dq, ddq), -tau_max, tau_max)
            sim.step(tau)
            q, dq = sim.read()
            if 0 <= k < n_ref:
                errors.append(np.linalg.norm(robot.fk(q)[0] - setup.reference.position[k]))
            q_ref, dq_ref, shaped = q_next, v, nxt
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    # The tracking error is only measured here, not timed: fk per tick is ours' job after the
    # run; it is not part of the user's loop.
    return {"n_ticks": n_ticks, "wall_s": wall, "cpu_s": cpu,
            "tracking_rms_mm": float(1e3 * np.sqrt(np.mean(np.square(errors))))}


def _timed(cls: type, name: str, bucket: dict, key: str) -> type:
    return type(cls.__name__, (cls,), {name: _timed_method(getattr(cls, name), bucket, key)})


def plant_step_us(robot: PandaModel, rounds: int, n_steps: int = 3000) -> dict:
    """Median CPU time of a step plus readout (µs) of the ideal plant, the panda plant's plain
    step and its fused one, holding the arm under gravity, in alternating rounds."""
    settings = ExecutorSettings(plant="panda")
    plants = {"ideal": make_plant(ExecutorSettings(plant="ideal"), robot),
              "panda_plain": panda_plant(settings, robot, PandaPlant),
              "panda_fused": panda_plant(settings, robot, FusedPandaPlant)}
    hold = robot.inverse_dynamics(robot.q_neutral, np.zeros(robot.nq),
                                  np.zeros(robot.nq)).tolist()
    times: dict[str, list[float]] = {name: [] for name in plants}
    try:
        for _ in range(rounds):
            for name, plant in plants.items():
                plant.reset(robot.q_neutral)
                plant.state()
                t0 = time.process_time()
                for _ in range(n_steps):
                    plant.step(hold)
                    plant.state()
                times[name].append(1e6 * (time.process_time() - t0) / n_steps)
    finally:
        for plant in plants.values():
            plant.close()
    med = {name: float(np.median(values)) for name, values in times.items()}
    return {**{f"{name}_us": round(value, 2) for name, value in med.items()},
            "fused_vs_plain_ratio": round(med["panda_fused"] / med["panda_plain"], 3),
            "fused_vs_ideal_ratio": round(med["panda_fused"] / med["ideal"], 3),
            "plain_vs_ideal_ratio": round(med["panda_plain"] / med["ideal"], 3)}


def _timed_method(method, bucket: dict, key: str):
    def wrapper(*args, **kwargs):
        t0 = time.process_time()
        try:
            return method(*args, **kwargs)
        finally:
            bucket[key] += time.process_time() - t0

    return wrapper


def tick_split(plan, settings: ExecutorSettings, robot: PandaModel) -> dict:
    """CPU µs per tick in the plant, the QP, ruckig, the joint control and the rest, from one
    timed run (the joint control's observer and torque-limit QP are part of its figure)."""
    keys = ("sim", "qp", "ruckig", "joints", "observer", "torque_qp")
    bucket = dict.fromkeys(keys, 0.0)
    saved = (execution_module.make_plant, execution_module.FusedDiffIKController,
             execution_module.CartesianShaper, loop_module.JointTorqueControl)

    def timed_plant(settings, robot):
        plant = saved[0](settings, robot)
        plant.step = _timed_method(plant.step, bucket, "sim")
        plant.state = _timed_method(plant.state, bucket, "sim")
        return plant

    execution_module.make_plant = timed_plant
    # The loop calls the controller's command (its step only through it).
    execution_module.FusedDiffIKController = _timed(FusedDiffIKController, "command", bucket,
                                                    "qp")
    execution_module.CartesianShaper = _timed(CartesianShaper, "advance", bucket, "ruckig")
    joints = _timed(saved[3], "command", bucket, "joints")
    update = AccelerationObserver.update
    # The fast path runs the observer inline in its command: not timed apart (null).
    inline = saved[3] is not JointTorqueControl
    if not inline:  # the plain class: the mass matrix, the observer's update
        joints = _timed(joints, "_inertia", bucket, "observer")
        AccelerationObserver.update = _timed(AccelerationObserver, "update", bucket,
                                             "observer").update
    loop_module.JointTorqueControl = _timed(joints, "_within_torque", bucket, "torque_qp")
    try:
        s = execute(plan, replace(settings, reference_worker=False), robot=robot).summary
    finally:
        (execution_module.make_plant, execution_module.FusedDiffIKController,
         execution_module.CartesianShaper, loop_module.JointTorqueControl) = saved
        AccelerationObserver.update = update
    n = s["n_ticks"]
    per_tick = {name: 1e6 * value / n for name, value in bucket.items()}
    total = 1e6 * s["cpu_time_s"] / n
    outer = per_tick["sim"] + per_tick["qp"] + per_tick["ruckig"] + per_tick["joints"]
    return {"sim_step_us": round(per_tick["sim"], 2), "qp_us": round(per_tick["qp"], 2),
            "ruckig_us": round(per_tick["ruckig"], 2),
            "joint_control_us": round(per_tick["joints"], 2),
            "joint_control_observer_us": None if inline else round(per_tick["observer"], 2),
            "joint_control_torque_qp_us": round(per_tick["torque_qp"], 2),
            "rest_us": round(total - outer, 2), "loop_tick_cpu_us": round(total, 2)}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="alternating rounds (median)")
    parser.add_argument("--joint-control", choices=("fused", "plain"), default="fused",
                        help="the joint control every loop runs (plain: the reference class)")
    parser.add_argument("--reference", choices=("pipelined", "batched", "per-tick"),
                        default="pipelined", help="the chain shaper -> QP in a worker process, "
                        "a batch ahead in the loop's process, or one tick at a time")
    args = parser.parse_args(argv)
    loop_class, batch = loop_module.JointTorqueControl, loop_module.REFERENCE_BATCH_TICKS
    if args.joint_control == "plain":
        loop_module.JointTorqueControl = JointTorqueControl
    if args.reference == "per-tick":
        loop_module.REFERENCE_BATCH_TICKS = 0
    try:
        return _main(args)
    finally:
        loop_module.JointTorqueControl, loop_module.REFERENCE_BATCH_TICKS = loop_class, batch


def _median(summaries: list[dict], key: str) -> float:
    return float(np.median([r[key] for r in summaries]))


def _with_cpu(result) -> dict:  # the summary, with the CPU time of the loop and the worker
    return {**result.summary, "loop_cpu_s": result.cpu_s["loop"],
            "worker_cpu_s": result.cpu_s["reference_worker"]}


def _us_per_tick(summaries: list[dict], key: str) -> float:  # median of a time (s) per tick
    return float(np.median([1e6 * r[key] / r["n_ticks"] for r in summaries]))


def _main(args: argparse.Namespace) -> dict:
    load_before = os.getloadavg()
    robot = PandaModel()
    plan = load_plan(PLAN)
    worker = args.reference == "pipelined"
    settings = ExecutorSettings(plant="ideal", plots=False, reference_worker=worker)
    # The realistic plant at its own preset (its gains, the rate box in the controller).
    panda_settings = ExecutorSettings(plant="panda", plots=False, reference_worker=worker)
    ours, pinks, baselines, pandas = [], [], [], []
    for _ in range(args.runs):
        baselines.append(bare_sim_step_us(robot))
        ours.append(_with_cpu(execute(plan, settings, robot=robot)))
        pandas.append(_with_cpu(execute(plan, panda_settings, robot=robot)))
        pinks.append(pink_loop(plan, settings, robot))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        written = execute(plan, settings, Path(tmp) / "run", robot=robot).summary
        end_to_end_s = time.perf_counter() - t0
    split = tick_split(plan, settings, robot)
    panda_split = tick_split(plan, panda_settings, robot)
    steps = plant_step_us(robot, args.runs)
    commands = joint_command_us(robot, args.runs)

    s = ours[0]
    n = s["n_ticks"]
    rtf = _median(ours, "real_time_factor")
    tick_us = _us_per_tick(ours, "wall_time_s")
    baseline_us = float(np.median(baselines))
    pink_rtf = float(np.median([p["n_ticks"] * settings.dt / p["wall_s"] for p in pinks]))
    pink_tick_us = float(np.median([1e6 * p["wall_s"] / p["n_ticks"] for p in pinks]))
    vs_pink = rtf / pink_rtf
    tick_vs_step = tick_us / baseline_us
    # The same in process CPU time, which other processes preempting this one do not inflate.
    tick_cpu_us = _us_per_tick(ours, "loop_cpu_s")
    pink_tick_cpu_us = float(np.median([1e6 * p["cpu_s"] / p["n_ticks"] for p in pinks]))
    panda_tick_us = _us_per_tick(pandas, "wall_time_s")
    panda_tick_cpu_us = _us_per_tick(pandas, "loop_cpu_s")
    panda_ratio = panda_tick_us / tick_us
    worker_cpu_us = _us_per_tick(ours, "worker_cpu_s")
    total_us = _us_per_tick(ours, "cpu_time_s")  # the loop's and the worker's
    panda_total_us = _us_per_tick(pandas, "cpu_time_s")
    report = {
        "benchmark": "executor closed loop, shipped circle (9 s), 1 kHz, DAQP",
        "status": s["status"], "n_ticks": n, "runs": args.runs,
        "joint_control": args.joint_control,
        "reference": ours[0]["reference"]["kind"],  # pipelined: in a worker process
        "reference_worker_unavailable": ours[0]["reference"]["worker_unavailable"],
        "reference_batch_ticks": loop_module.REFERENCE_BATCH_TICKS,
        "real_time_factor": round(rtf, 3),
        "real_time_factor_runs": [round(r["real_time_factor"], 3) for r in ours],
        "real_time_factor_cpu": round(_median(ours, "real_time_factor_cpu"), 3),
        "real_time_factor_end_to_end": round(written["sim_time_s"] / end_to_end_s, 3),
        "loop_tick_us": round(tick_us, 2),
        "control_tick_us_median": round(_median(ours, "tick_us_median"), 2),
        "qp_solve_us_median": round(_median(ours, "qp_solve_us_median"), 2),
        "baseline_sim_step_us_median": round(baseline_us, 2),
        "loop_tick_vs_sim_step_ratio": round(tick_vs_step, 3),
        "loop_tick_cpu_us": round(tick_cpu_us, 2),
        "loop_tick_cpu_vs_sim_step_ratio": round(tick_cpu_us / baseline_us, 3),
        "reference_worker_cpu_us_per_tick": round(worker_cpu_us, 2),
        "loop_tick_cpu_total_us": round(total_us, 2),
        "loop_tick_cpu_total_vs_sim_step_ratio": round(total_us / baseline_us, 3),
        "pink_loop": {"real_time_factor": round(pink_rtf, 3),
                      "loop_tick_us": round(pink_tick_us, 2),
                      "tracking_rms_mm": round(pinks[0]["tracking_rms_mm"], 4),
                      "tick_vs_sim_step_ratio": round(pink_tick_us / baseline_us, 3),
                      "loop_tick_cpu_us": round(pink_tick_cpu_us, 2)},
        "ours_vs_pink_real_time_factor_ratio": round(vs_pink, 3),
        "ours_vs_pink_real_time_factor_ratio_cpu": round(pink_tick_cpu_us / total_us, 3),
        # The realistic plant is the command line's default (the headline figures above are
        # the ideal plant's): its own real-time factor and tick against the bare step.
        "panda_plant": {"status": pandas[0]["status"],
                        "real_time_factor": round(_median(pandas, "real_time_factor"), 3),
                        "loop_tick_us": round(panda_tick_us, 2),
                        "tick_vs_sim_step_ratio": round(panda_tick_us / baseline_us, 3),
                        "loop_tick_cpu_us": round(panda_tick_cpu_us, 2),
                        "loop_tick_cpu_total_us": round(panda_total_us, 2),
                        "tracking_rms_mm": round(pandas[0]["tracking_rms_mm"], 4)},
        "panda_vs_ideal_tick_ratio": round(panda_ratio, 3),
        "panda_vs_ideal_tick_ratio_cpu": round(panda_tick_cpu_us / tick_cpu_us, 3),
        "plant_step_us": steps, "joint_command_us": commands,
        "tick_split_us": split, "panda_tick_split_us": panda_split,
        "split_vs_sim_step_ratio": {key.removesuffix("_us"): round(value / baseline_us, 3)
                                    for key, value in split.items() if value is not None},
        "tracking_rms_mm": round(s["tracking_rms_mm"], 4),
        # 1-, 5- and 15-minute load averages when the bench started and ended.
        "load_average": {"start": [round(x, 2) for x in load_before],
                         "end": [round(x, 2) for x in os.getloadavg()]},
        "cpu_count": os.cpu_count(), "caveat": CAVEAT,
        "targets": {"real_time_factor": TARGET_RTF, "ours_vs_pink": TARGET_VS_PINK,
                    "loop_tick_vs_sim_step": TARGET_TICK_VS_STEP,
                    "panda_vs_ideal_tick": TARGET_PANDA_VS_IDEAL},
        "targets_met": {"real_time_factor": bool(rtf >= TARGET_RTF),
                        "ours_vs_pink": bool(vs_pink >= TARGET_VS_PINK),
                        "loop_tick_vs_sim_step": bool(tick_vs_step <= TARGET_TICK_VS_STEP),
                        "panda_vs_ideal_tick": bool(panda_ratio <= TARGET_PANDA_VS_IDEAL)},
    }
    print(json.dumps(report))
    return report


if __name__ == "__main__":
    main()
