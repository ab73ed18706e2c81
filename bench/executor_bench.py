"""Benchmark of the executor's closed loop at 1 kHz; prints one JSON object.

Measured in one process, one after the other:

- a baseline: the bare simulator (``PandaSim.step`` + ``PandaSim.read``, i.e. PyBullet's
  torque command, step and joint readout) holding the arm under gravity-compensating torques,
  so that the loop's cost is also reported as a ratio to it (these machines are shared and
  noisy: the ratios are the comparable numbers);
- the closed loop on the shipped circle (9 s of plan, 9.4 s simulated), recording included,
  ``--runs`` times: real-time factor (simulated / wall time, median), also against the
  process's CPU time (immune to preemption, not to a busy core's slowdown), and the control
  tick (ruckig shaping + QP) median and 99th percentile;
- the same once end to end (setup, time scaling, loop, ``log.parquet`` and ``summary.json``
  written; no plots);
- the split of a loop tick, from one more run whose simulator, shaper and controller are
  wrapped in timers: simulator (step + readout), QP (``DiffIKController.step``), ruckig
  (``CartesianShaper.advance``) and the rest (computed torque, kinematics for the watchdog,
  recording, watchdog, bookkeeping, and the record's completion after the run), in µs per
  tick (means, so that they add up to the wall time per tick).

Target: a real-time factor of at least 12 for the closed loop. It is a quiet-machine number:
every part slows down on a loaded machine (``load_average`` is reported), so compare the
ratios across machines, not the absolute times.

Usage: ``python bench/executor_bench.py [--runs N]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import executor.loop as loop_module  # noqa: E402
from controllers.diffik import DiffIKController  # noqa: E402
from controllers.panda import PandaModel  # noqa: E402
from executor.loop import execute  # noqa: E402
from executor.plan import load_plan  # noqa: E402
from executor.settings import ExecutorSettings  # noqa: E402
from executor.shaping import CartesianShaper  # noqa: E402
from executor.sim import PandaSim  # noqa: E402

TARGET_RTF = 12.0
PLAN = Path(__file__).resolve().parents[1] / "plans" / "circle.csv"
CAVEAT = ("Shared machine: absolute times grow with its load (see load_average); the ratios to "
          "the bare simulator step of the same run are the comparable numbers. The 12x target "
          "is meant for a quiet machine.")


def bare_sim_step_us(robot: PandaModel, n_steps: int = 3000) -> float:
    """Median time of one simulator step plus joint readout, gravity-compensated (µs)."""
    with PandaSim(robot.urdf_path, robot.joint_names) as sim:
        sim.reset(robot.q_neutral)
        hold = robot.inverse_dynamics(robot.q_neutral, np.zeros(robot.nq), np.zeros(robot.nq))
        times = np.empty(n_steps)
        for i in range(n_steps):
            t0 = time.perf_counter()
            sim.step(hold)
            sim.read()
            times[i] = time.perf_counter() - t0
    return float(1e6 * np.median(times))


class _Timers:
    """Seconds spent in the wrapped calls of one run."""

    sim = qp = ruckig = 0.0


class _TimedSim(PandaSim):
    def step(self, torques):
        t0 = time.perf_counter()
        super().step(torques)
        _Timers.sim += time.perf_counter() - t0

    def read(self):
        t0 = time.perf_counter()
        state = super().read()
        _Timers.sim += time.perf_counter() - t0
        return state


class _TimedController(DiffIKController):
    def step(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return super().step(*args, **kwargs)
        finally:
            _Timers.qp += time.perf_counter() - t0


class _TimedShaper(CartesianShaper):
    def advance(self, k):
        t0 = time.perf_counter()
        try:
            return super().advance(k)
        finally:
            _Timers.ruckig += time.perf_counter() - t0


def tick_split(plan, settings: ExecutorSettings, robot: PandaModel) -> dict:
    """µs per tick in the simulator, the QP, ruckig and the rest, from one timed run."""
    saved = loop_module.PandaSim, loop_module.DiffIKController, loop_module.CartesianShaper
    _Timers.sim = _Timers.qp = _Timers.ruckig = 0.0
    loop_module.PandaSim = _TimedSim
    loop_module.DiffIKController = _TimedController
    loop_module.CartesianShaper = _TimedShaper
    try:
        s = execute(plan, settings, robot=robot).summary
    finally:
        loop_module.PandaSim, loop_module.DiffIKController, loop_module.CartesianShaper = saved
    n = s["n_ticks"]
    per_tick = {name: 1e6 * getattr(_Timers, name) / n for name in ("sim", "qp", "ruckig")}
    total = 1e6 * s["wall_time_s"] / n
    return {
        "sim_step_us": round(per_tick["sim"], 2),
        "qp_us": round(per_tick["qp"], 2),
        "ruckig_us": round(per_tick["ruckig"], 2),
        "rest_us": round(total - sum(per_tick.values()), 2),
        "loop_tick_us": round(total, 2),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="closed-loop runs (median)")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    robot = PandaModel()
    plan = load_plan(PLAN)
    settings = ExecutorSettings(plots=False)
    baseline_us = bare_sim_step_us(robot)
    runs = [execute(plan, settings, robot=robot).summary for _ in range(args.runs)]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        written = execute(plan, settings, Path(tmp) / "run", robot=robot).summary
        end_to_end_s = time.perf_counter() - t0
    split = tick_split(plan, settings, robot)

    def median(key: str) -> float:
        return float(np.median([s[key] for s in runs]))

    s = runs[0]
    rtf = median("real_time_factor")
    loop_tick_us = 1e6 * median("wall_time_s") / s["n_ticks"]
    report = {
        "benchmark": "executor closed loop, shipped circle (9 s), 1 kHz, DAQP",
        "status": s["status"],
        "n_ticks": s["n_ticks"],
        "runs": args.runs,
        "real_time_factor": round(rtf, 3),
        "real_time_factor_runs": [round(r["real_time_factor"], 3) for r in runs],
        "real_time_factor_cpu": round(median("real_time_factor_cpu"), 3),
        "real_time_factor_end_to_end": round(written["sim_time_s"] / end_to_end_s, 3),
        "loop_tick_us_mean": round(loop_tick_us, 2),
        "control_tick_us_median": round(median("tick_us_median"), 2),
        "control_tick_us_p99": round(median("tick_us_p99"), 2),
        "qp_solve_us_median": round(median("qp_solve_us_median"), 2),
        "tick_split_us": split,
        "baseline_sim_step_us_median": round(baseline_us, 2),
        "loop_tick_vs_sim_step_ratio": round(loop_tick_us / baseline_us, 3),
        "split_vs_sim_step_ratio": {key.removesuffix("_us"): round(value / baseline_us, 3)
                                    for key, value in split.items()},
        "qp_share_of_loop_tick": round(split["qp_us"] / split["loop_tick_us"], 3),
        "rest_share_of_loop_tick": round(split["rest_us"] / split["loop_tick_us"], 3),
        "tracking_rms_mm": round(s["tracking_rms_mm"], 4),
        # 1-, 5- and 15-minute load averages when the bench started and ended.
        "load_average": {"start": [round(x, 2) for x in load_before],
                         "end": [round(x, 2) for x in os.getloadavg()]},
        "cpu_count": os.cpu_count(),
        "caveat": CAVEAT,
        "target_real_time_factor": TARGET_RTF,
        "targets_met": {"real_time_factor": bool(rtf >= TARGET_RTF)},
    }
    print(json.dumps(report))
    return report


if __name__ == "__main__":
    main()
