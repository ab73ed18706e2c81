"""Benchmark of the executor's closed loop at 1 kHz; prints one JSON object.

Measured in one process, one after the other:

- the control tick (ruckig shaping + kinematics + QP) of a closed-loop run of the shipped
  circle, median and 99th percentile (µs);
- the closed loop's real-time factor (simulated / wall time), recording included, also against
  the process's CPU time (immune to preemption by other processes), and end to end (setup, time
  scaling, loop, ``log.parquet`` and ``summary.json`` written; no plots);
- a baseline: the bare simulator (PyBullet step + joint readout under zero torque) on the same
  machine in the same run, so the loop's cost is also reported as a ratio to it (these machines
  are shared and noisy: the ratio is the comparable number).

Target: a real-time factor of at least 12 for the closed loop.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.panda import PandaModel  # noqa: E402
from executor.loop import ExecutorSettings, execute  # noqa: E402
from executor.plan import load_plan  # noqa: E402
from executor.sim import PandaSim  # noqa: E402

TARGET_RTF = 12.0
PLAN = Path(__file__).resolve().parents[1] / "plans" / "circle.csv"


def bare_sim_step_us(robot: PandaModel, n_steps: int = 3000) -> float:
    """Median time of one simulator step plus joint readout, zero torques (µs)."""
    with PandaSim(robot.urdf_path, robot.joint_names) as sim:
        sim.reset(robot.q_neutral)
        zero = np.zeros(robot.nq)
        times = np.empty(n_steps)
        for i in range(n_steps):
            t0 = time.perf_counter()
            sim.step(zero)
            sim.read()
            times[i] = time.perf_counter() - t0
    return float(1e6 * np.median(times))


def main() -> dict:
    robot = PandaModel()
    plan = load_plan(PLAN)
    settings = ExecutorSettings(plots=False)
    baseline_us = bare_sim_step_us(robot)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = execute(plan, settings, Path(tmp) / "run", robot=robot)
        end_to_end_s = time.perf_counter() - t0
    s = result.summary
    loop_tick_us = 1e6 * s["wall_time_s"] / s["n_ticks"]
    report = {
        "benchmark": "executor closed loop, shipped circle (9 s), 1 kHz, DAQP",
        "status": s["status"],
        "n_ticks": s["n_ticks"],
        "control_tick_us_median": round(s["tick_us_median"], 2),
        "control_tick_us_p99": round(s["tick_us_p99"], 2),
        "qp_solve_us_median": round(s["qp_solve_us_median"], 2),
        "loop_tick_us_mean": round(loop_tick_us, 2),
        "real_time_factor": round(s["real_time_factor"], 3),
        "real_time_factor_cpu": round(s["real_time_factor_cpu"], 3),
        "real_time_factor_end_to_end": round(s["sim_time_s"] / end_to_end_s, 3),
        "baseline_sim_step_us_median": round(baseline_us, 2),
        "loop_tick_vs_sim_step_ratio": round(loop_tick_us / baseline_us, 3),
        "qp_share_of_loop_tick": round(s["qp_solve_us_median"] / loop_tick_us, 3),
        "tracking_rms_mm": round(s["tracking_rms_mm"], 4),
        "target_real_time_factor": TARGET_RTF,
        "targets_met": {"real_time_factor": bool(s["real_time_factor"] >= TARGET_RTF)},
    }
    print(json.dumps(report))
    return report


if __name__ == "__main__":
    main()
