"""Benchmark of parallel batch rollouts; prints one JSON object.

The same batch of 8 short plans (half circles of 1.3 s at different heights, 1 kHz, DAQP, no
files) runs through :func:`scenarios.batch.run_batch` with joblib at ``jobs=1`` (in this
process, one after the other: the baseline) and ``jobs=2`` (two worker processes), alternating,
best of two each. The pool's workers are started and warmed up by a first small batch that is
not timed (starting a worker and importing the stack is a one-off cost of a few seconds per
process). The results of both runs must be identical apart from the wall-clock entries.

Target: a speedup (``jobs=1`` time / ``jobs=2`` time) of at least 1.7 on two cores. The machines
are shared (other processes, hypervisor steal), so the same run also measures the speedup the
machine offers to a pure CPU-bound task through the same joblib pool, interleaved with the
batch runs (``ceiling_speedup_cpu_bound_task``): a low batch speedup with a low ceiling means
the cores were busy, not that the batch does not scale.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from executor.plan import circle_plan  # noqa: E402
from executor.settings import ExecutorSettings  # noqa: E402
from scenarios.batch.runner import run_batch  # noqa: E402
from scenarios.batch.tables import without_timing  # noqa: E402

TARGET_SPEEDUP = 1.7
N_PLANS = 8
REPEATS = 2


def _spin(n: int) -> int:
    """A fixed amount of pure-Python CPU work (no I/O, no shared state)."""
    total = 0
    for i in range(n):
        total += i * i % 7
    return total


def timed_spin(jobs: int, n_tasks: int = N_PLANS, size: int = 3_000_000) -> float:
    from joblib import Parallel, delayed

    t0 = time.perf_counter()
    Parallel(n_jobs=jobs, backend="loky")(delayed(_spin)(size) for _ in range(n_tasks))
    return time.perf_counter() - t0


def timed(plans, settings, jobs: int) -> tuple[float, list[dict]]:
    t0 = time.perf_counter()
    summaries = run_batch(plans, settings, jobs=jobs, backend="joblib", progress=False)
    return time.perf_counter() - t0, summaries


def main() -> dict:
    plans = [circle_plan(center=(0.45, 0.0, 0.40 + 0.01 * i), frequency_hz=0.5, turns=0.5,
                         ease_s=0.3) for i in range(N_PLANS)]
    settings = ExecutorSettings(settle_s=0.1, plots=False)
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    run_batch(plans[:2], settings, jobs=2, backend="joblib", progress=False)
    warmup_s = time.perf_counter() - t0
    timed_spin(2, n_tasks=2, size=10)  # the pool's workers learn _spin
    serial, parallel, spin1, spin2 = [], [], [], []
    for _ in range(REPEATS):
        serial.append(timed(plans, settings, 1))
        spin1.append(timed_spin(1))
        parallel.append(timed(plans, settings, 2))
        spin2.append(timed_spin(2))
    serial_s = min(t for t, _ in serial)
    parallel_s = min(t for t, _ in parallel)
    ceiling = min(spin1) / min(spin2)
    results = [[without_timing(s) for s in summaries] for _, summaries in serial + parallel]
    speedup = serial_s / parallel_s
    sim_s = sum(s["sim_time_s"] for s in serial[0][1])
    report = {
        "benchmark": f"run_batch, {N_PLANS} half circles of 1.3 s, joblib jobs=1 vs jobs=2",
        "n_plans": N_PLANS,
        "statuses_ok": all(s["status"] == "ok" for s in serial[0][1]),
        "simulated_s_total": round(sim_s, 3),
        "pool_warmup_s": round(warmup_s, 3),
        "jobs1_wall_s": round(serial_s, 3),
        "jobs2_wall_s": round(parallel_s, 3),
        "jobs1_wall_s_all": [round(t, 3) for t, _ in serial],
        "jobs2_wall_s_all": [round(t, 3) for t, _ in parallel],
        "speedup_jobs2_vs_jobs1": round(speedup, 3),
        "ceiling_speedup_cpu_bound_task": round(ceiling, 3),
        "identical_results": all(r == results[0] for r in results),
        "load_average_1min_before": round(load_before, 2),
        "cpu_count": os.cpu_count(),
        "target_speedup": TARGET_SPEEDUP,
        "targets_met": {"speedup": bool(speedup >= TARGET_SPEEDUP)},
    }
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
