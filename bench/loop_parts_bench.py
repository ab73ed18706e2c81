"""Benchmark of two alternatives to calls of the loop's tick: are they cheaper than what it runs?

- the orientation error ``log3(R_ref R^T)``: Pinocchio's ``pin.log3`` (what
  :meth:`controllers.tasks.FrameTask.twist_to` calls) against the same map on Python floats
  (:func:`log3_floats`: Pinocchio's arithmetic of the nominal branch, its renormalization
  included; ``pin.log3`` near pi), alone (CPU µs per call, medians of alternating rounds) and
  inside the loop (a timer around each call of a whole circle run, ideal plant; the timer's
  own cost is the same for both, so their difference is the figure), with the largest
  difference of the two results over random rotations (angles near 0, moderate, near pi);
- the watchdog's forward kinematics: ``forwardKinematics`` and ``updateFramePlacement`` of
  the TCP frame (what :meth:`executor.loop.ControlLoop.faults` called before) against one
  ``framesForwardKinematics`` (all frames, what it calls now), alone and inside the loop
  (timed as above);
- the chain shaper -> QP one tick at a time (:class:`executor.reference_batched.ReferenceChain`)
  against a batch of ticks ahead (:class:`~executor.reference_batched.BatchedReference`, what
  the loop runs): CPU µs per tick of whole circle runs on the ideal and the panda plant,
  alternating rounds, their ratio and each against the bare simulator step of the same rounds.

Usage: ``python bench/loop_parts_bench.py [--rounds N]``; prints JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import controllers.tasks as tasks_module  # noqa: E402
import executor.loop as loop_module  # noqa: E402
from controllers.panda import PandaModel  # noqa: E402
from executor import ExecutorSettings, execute, load_plan  # noqa: E402

PLAN = Path(__file__).resolve().parents[1] / "plans" / "circle.csv"
_EPS = float(np.finfo(float).eps)
_PREC = _EPS ** (1.0 / 3.0)  # Pinocchio's TaylorSeriesExpansion<double>::precision<2>()
_log3 = pin.log3


def log3_floats(R: np.ndarray) -> list[float]:
    """``log3(R)`` (rad), three floats: Pinocchio's nominal branch on Python floats.

    Columns 0 and 1 normalized, ``c2 = c0 x c1``, ``c0 = c1 x c2``; ``theta = acos((tr - 1) /
    2)`` (``sqrt(2 (1 - cos))`` within Pinocchio's precision of 0), ``theta / sin(theta)``
    (its Taylor series below that precision) times the antisymmetric part. Within that
    precision of pi, ``pin.log3``.
    """
    (r00, r01, _), (r10, r11, _), (r20, r21, _) = R.tolist()
    n0 = math.sqrt(r00 * r00 + r10 * r10 + r20 * r20)
    n1 = math.sqrt(r01 * r01 + r11 * r11 + r21 * r21)
    a0, a1, a2 = r00 / n0, r10 / n0, r20 / n0
    b0, b1, b2 = r01 / n1, r11 / n1, r21 / n1
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    a0, a1, a2 = b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0
    tr = a0 + b1 + c2
    cos = (tr - 1.0) / 2.0
    if cos < -1.0 + _PREC:
        return _log3(R).tolist()
    w0, w1, w2 = 0.5 * (b2 - c1), 0.5 * (c0 - a2), 0.5 * (a1 - b0)
    theta = math.acos(cos) if tr <= 3.0 - _PREC else math.sqrt(2.0 * (1.0 - cos) + _EPS * _EPS)
    if theta >= _PREC:
        t = theta / math.sin(theta)
    else:
        n2 = w0 * w0 + w1 * w1 + w2 * w2
        t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
    return [t * w0, t * w1, t * w2]


class _Floats(list):
    """Three floats where ``twist_to`` expects an array: its ``tolist`` is free."""

    def tolist(self) -> list:
        return self


def _largest_difference(n: int = 20000, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    scales = (1e-9, 1e-6, 1e-3, 0.1, 1.0, 3.0, math.pi - 1e-3, math.pi - 1e-7)
    worst = 0.0
    for k in range(n):
        axis = rng.normal(size=3)
        axis *= rng.uniform(0.0, 1.0) * scales[k % len(scales)] / np.linalg.norm(axis)
        base = pin.exp3(rng.normal(size=3))
        R = (base @ pin.exp3(axis)) @ base.T
        worst = max(worst, float(np.abs(np.array(log3_floats(R)) - _log3(R)).max()))
    return worst


def _alone_us(calls: dict, rounds: int, number: int = 20000) -> dict:
    times = {name: [] for name in calls}
    for _ in range(rounds):  # alternating, so that the load hits all alike
        for name, call in calls.items():
            cpu0 = time.process_time()
            timeit.timeit(call, number=number)
            times[name].append(1e6 * (time.process_time() - cpu0) / number)
    return {name: round(float(np.median(t)), 3) for name, t in times.items()}


def _in_loop_us(rounds: int, module, name: str, variants: dict) -> dict:
    """CPU µs per call of ``module.name`` inside the loop, timer included, for each variant."""
    robot, plan = PandaModel(), load_plan(PLAN)
    settings = ExecutorSettings(plant="ideal", plots=False)
    spent = {key: [] for key in variants}
    original = getattr(module, name)
    execute(plan, settings, robot=robot)  # warm-up
    try:
        for _ in range(rounds):
            for key, fn in variants.items():
                total = [0.0, 0]

                def timed(*args, fn=fn, total=total):
                    cpu0 = time.process_time()
                    out = fn(*args)
                    total[0] += time.process_time() - cpu0
                    total[1] += 1
                    return out

                setattr(module, name, timed)
                execute(plan, settings, robot=robot)
                spent[key].append(1e6 * total[0] / total[1])
    finally:
        setattr(module, name, original)
    return {key: round(float(np.median(t)), 3) for key, t in spent.items()}


def _watchdog_fk_in_loop_us(rounds: int, frame: int) -> dict:
    """:func:`_in_loop_us` of the watchdog's kinematics, each variant in the loop's call."""
    def fk_and_frame(model, data, q):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacement(model, data, frame)

    return _in_loop_us(rounds, loop_module, "_frames_forward_kinematics",
                       {"fk_and_frame": fk_and_frame, "frames_fk": pin.framesForwardKinematics})


def _reference_chain_tick_us(rounds: int) -> dict:
    """CPU µs per tick of whole runs with the chain per tick and a batch ahead (medians of
    alternating rounds), on each plant; the bare step of the same rounds."""
    from bench.executor_bench import bare_sim_step_us

    robot, plan = PandaModel(), load_plan(PLAN)
    variants = {"per_tick": 0, "batched": loop_module.REFERENCE_BATCH_TICKS}
    spent = {(key, plant): [] for key in variants for plant in ("ideal", "panda")}
    steps = []
    try:
        for _ in range(rounds):
            steps.append(bare_sim_step_us(robot))
            for key, batch in variants.items():
                loop_module.REFERENCE_BATCH_TICKS = batch
                for plant in ("ideal", "panda"):
                    s = execute(plan, ExecutorSettings(plant=plant, plots=False),
                                robot=robot).summary
                    spent[(key, plant)].append(1e6 * s["cpu_time_s"] / s["n_ticks"])
    finally:
        loop_module.REFERENCE_BATCH_TICKS = variants["batched"]
    step = float(np.median(steps))
    med = {name: float(np.median(t)) for name, t in spent.items()}
    out: dict = {"batch_ticks": variants["batched"], "bare_sim_step_us": round(step, 2)}
    for plant in ("ideal", "panda"):
        per_tick, batched = med[("per_tick", plant)], med[("batched", plant)]
        out[plant] = {"per_tick_us": round(per_tick, 2), "batched_us": round(batched, 2),
                      "batched_vs_per_tick_ratio": round(batched / per_tick, 3),
                      "per_tick_vs_sim_step_ratio": round(per_tick / step, 3),
                      "batched_vs_sim_step_ratio": round(batched / step, 3)}
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds (median)")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    load_before = os.getloadavg()
    robot = PandaModel()
    R_ref = pin.utils.rotate("z", 0.3) @ pin.utils.rotate("x", 2.5)
    R_err = (R_ref @ pin.exp3(np.array([1e-4, -2e-4, 3e-4]))) @ R_ref.T  # a tracking error
    alone = _alone_us({"pin_log3": lambda: _log3(R_err).tolist(),
                       "floats": lambda: log3_floats(R_err)}, args.rounds)
    in_loop = _in_loop_us(args.rounds, tasks_module, "_log3",
                          {"pin_log3": _log3, "floats": lambda R: _Floats(log3_floats(R))})
    model, data, frame = robot.model, robot.data, robot.tcp_frame_id
    q = robot.q_neutral.copy()
    fk = _alone_us({"fk_and_frame": lambda: (pin.forwardKinematics(model, data, q),
                                             pin.updateFramePlacement(model, data, frame)),
                    "frames_fk": lambda: pin.framesForwardKinematics(model, data, q)},
                   args.rounds)
    out = {"orientation_error_alone_us": alone,
           "orientation_error_in_loop_us_with_timer": in_loop,
           "floats_minus_pin_in_loop_us": round(in_loop["floats"] - in_loop["pin_log3"], 3),
           "floats_vs_pin_largest_difference_rad": _largest_difference(),
           "watchdog_fk_alone_us": fk,
           "watchdog_fk_in_loop_us_with_timer": _watchdog_fk_in_loop_us(args.rounds, frame),
           "reference_chain_tick_cpu_us": _reference_chain_tick_us(args.rounds),
           "load_average": [round(x, 2) for x in (*load_before, *os.getloadavg())]}
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
