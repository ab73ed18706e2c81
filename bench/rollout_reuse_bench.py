"""Benchmark of executed rollouts that reuse their simulator; prints one JSON object.

The rollouts are those of the executed REPS experiment (``python -m scenarios reps --execute``):
plans drawn from the feeding scenario's weight-space search distribution, executed on the
realistic plant (the command line's default) without run folders, scored by their track. Each
rollout runs twice, alternating which goes first: through the plain path, as the batch worker
ran them before (:func:`executor.execution.execute` with a model reused, a plant built and
closed per run, the IK's normal equations solved by ``scipy.linalg.solve``), and through
:class:`executor.reuse.RolloutSession` (model and plant kept, the IK on
:func:`controllers.panda.solve_spd`). Reported: the median time of a rollout each way, and
their ratio (plain / reuse); the same run times the parts of a rollout's set-up (building and
closing the plant; the preparation of the reference with its time scaling, whose IK pass is
most of it, with either solve) and takes the control loop's own time from the summaries. The
two paths must give identical summaries (apart from the wall-clock entries) and tracks.

No target: both changes remove set-up only, a few percent of a rollout whose control loop is
most of its cost (docs/design.md, "Executor: rollouts that reuse their simulator"). On a shared
machine the loops of 8 rollouts vary by about 15 % from run to run, more than the change, so
the whole rollouts' ratio is noisy; ``setup_saved_s`` (the plant's set-up plus the
preparation's gain, timed apart) and ``ratio_from_parts`` are the steadier figures.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import controllers.panda as panda  # noqa: E402
from controllers.panda import PandaModel  # noqa: E402
from executor.execution import execute  # noqa: E402
from executor.plants import make_plant  # noqa: E402
from executor.prepare import prepare_run  # noqa: E402
from executor.reuse import RolloutSession  # noqa: E402
from executor.settings import ExecutorSettings  # noqa: E402
from scenarios.batch.tables import without_timing  # noqa: E402
from scenarios.batch.worker import executed_on_plan_times  # noqa: E402
from scenarios.experiments.reps_learning import build_task, make_search  # noqa: E402
from scenarios.pipeline.plans import plan_from_samples  # noqa: E402

N_ROLLOUTS = 8


def feeding_plans(n: int) -> list:
    """``n`` plans of the executed REPS experiment's first batch (feeding, weight space)."""
    task = build_task("feeding", 0)
    search = make_search(task, "baseline", 1.0)
    draw = search.draw(n, np.random.default_rng(0))
    positions = search.model.trajectory(draw.weights)[0]
    return [plan_from_samples(task.model.promp_.times_, p) for p in positions]


@contextlib.contextmanager
def scipy_solve():
    """The IK's normal equations through ``scipy.linalg.solve``, as before ``solve_spd``."""
    fast = panda.solve_spd
    panda.solve_spd = lambda a, b: scipy.linalg.solve(a, b, assume_a="pos")
    try:
        yield
    finally:
        panda.solve_spd = fast


def _plain(plan, settings, robot):
    with scipy_solve():
        return execute(plan, settings, robot=robot)


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _same(a, b) -> bool:
    ta, tb = executed_on_plan_times(a), executed_on_plan_times(b)
    return (repr(without_timing(a.summary)) == repr(without_timing(b.summary))
            and all(np.array_equal(ta[k], tb[k]) for k in ta))


def main() -> dict:
    plans = feeding_plans(N_ROLLOUTS)
    base = dataclasses.replace(ExecutorSettings(plant="panda"), plots=False)
    robot = PandaModel()
    session = RolloutSession(robot)
    session.execute(plans[0], base)  # warm both paths' imports and caches, untimed
    _plain(plans[0], base, robot)
    plain, reuse, loop, loop_reuse, build, prepare, prepare_scipy = [], [], [], [], [], [], []
    identical = True
    for i, plan in enumerate(plans):
        settings = dataclasses.replace(base, seed=1000 + i)
        runs = [("plain", lambda p=plan, s=settings: _plain(p, s, robot)),
                ("reuse", lambda p=plan, s=settings: session.execute(p, s))]
        results = {}
        for name, fn in (runs if i % 2 == 0 else runs[::-1]):
            results[name], dt = _timed(fn)
            (plain if name == "plain" else reuse).append(dt)
        identical &= _same(results["plain"], results["reuse"])
        loop.append(float(results["plain"].summary["wall_time_s"]))
        loop_reuse.append(float(results["reuse"].summary["wall_time_s"]))
        build.append(_timed(lambda s=settings: make_plant(s, robot).close())[1])
        prepare.append(_timed(lambda p=plan, s=settings: prepare_run(p, s, robot))[1])
        with scipy_solve():
            prepare_scipy.append(_timed(lambda p=plan, s=settings: prepare_run(p, s, robot))[1])
    session.close()
    med = {k: float(np.median(v)) for k, v in (("plain", plain), ("reuse", reuse),
                                                ("loop", loop), ("loop_reuse", loop_reuse),
                                                ("build", build),
                                                ("prepare", prepare),
                                                ("prepare_scipy", prepare_scipy))}
    return {
        "benchmark": "executed REPS rollouts (feeding, plant panda): plain vs reused simulator",
        "n_rollouts": N_ROLLOUTS,
        "plain_rollout_s_median": med["plain"],
        "reuse_rollout_s_median": med["reuse"],
        "ratio_plain_over_reuse": med["plain"] / med["reuse"],
        "saved_s_per_rollout": med["plain"] - med["reuse"],
        "plant_build_and_close_s_median": med["build"],
        "prepare_run_s_median": med["prepare"],
        "prepare_run_scipy_solve_s_median": med["prepare_scipy"],
        "prepare_ratio_scipy_over_lapack": med["prepare_scipy"] / med["prepare"],
        "control_loop_s_median": med["loop"],
        "control_loop_reuse_s_median": med["loop_reuse"],
        "loop_fraction_of_plain": med["loop"] / med["plain"],
        # The parts the change removes, timed apart: steadier than the whole rollouts' ratio,
        # whose control loops vary by +-15 % from run to run on a shared machine.
        "setup_saved_s": med["build"] + med["prepare_scipy"] - med["prepare"],
        "ratio_from_parts": med["plain"] / (med["plain"] - med["build"] - med["prepare_scipy"]
                                            + med["prepare"]),
        "identical_results": bool(identical),
        "plain_rollout_s": plain,
        "reuse_rollout_s": reuse,
    }


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
