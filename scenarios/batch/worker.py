"""One item of a batch executed in a worker: :func:`run_item`, the function every backend runs.

It lives in its own importable module, so joblib's and Ray's workers find it by name whatever
module the launching process runs as ``__main__``. A worker keeps its model and its simulator
from one item to the next (:class:`executor.reuse.RolloutSession`), and its items write no
files unless they are given a run folder. :func:`run_item_with_track` also returns the
executed TCP motion on the plan's own time grid (:func:`executed_on_plan_times`), for
experiments that score what the arm did rather than the summary alone.
"""

from __future__ import annotations

import functools
import logging
import os
import signal

import numpy as np

from executor.execution import ExecutionResult
from executor.plan import Plan
from executor.reuse import RolloutSession
from executor.settings import ExecutorSettings

CRASHED = "crashed"
#: Test hook: a worker whose plan's ``source`` contains this variable's value kills its own
#: process with SIGKILL before executing it (how the tests show that a dead worker costs only
#: its item). Read in the worker, so it needs to be set before the batch starts.
KILL_HOOK_ENV = "SCENARIOS_BATCH_TEST_KILL_SOURCE"

#: One work item: (index in the batch, plan, settings, run folder or None).
Item = tuple[int, Plan, ExecutorSettings, str | None]


@functools.cache
def _session() -> RolloutSession:
    """One session per worker process: its Pinocchio model and its simulator, kept from one
    item to the next (:mod:`executor.reuse`, tested equal to executing each item afresh)."""
    return RolloutSession()


def _execute(item: Item) -> ExecutionResult:
    index, plan, settings, run_dir = item
    hook = os.environ.get(KILL_HOOK_ENV)
    if hook and hook in plan.source:  # the tests' stand-in for a worker that dies
        os.kill(os.getpid(), signal.SIGKILL)
    return _session().execute(plan, settings, run_dir)


def run_item(item: Item) -> tuple[int, dict]:
    """Execute one plan; an exception becomes a ``"crashed"`` summary, never escapes."""
    index, plan, _, run_dir = item
    try:
        summary = dict(_execute(item).summary)
    except Exception as exc:  # one broken execution must not take the batch down with it
        logging.getLogger(__name__).warning("%s: execution raised %s: %s", plan.source,
                                            type(exc).__name__, exc)
        return crashed_summary(item, exc)
    summary["batch_index"] = index
    summary["run_dir"] = run_dir
    return index, summary


def run_item_with_track(item: Item) -> tuple[int, dict]:
    """As :func:`run_item`, with the summary's ``"track"``: :func:`executed_on_plan_times`."""
    index, plan, _, run_dir = item
    try:
        result = _execute(item)
        summary = dict(result.summary)
        summary["track"] = executed_on_plan_times(result)
    except Exception as exc:  # as run_item
        logging.getLogger(__name__).warning("%s: execution raised %s: %s", plan.source,
                                            type(exc).__name__, exc)
        return crashed_summary(item, exc)
    summary["batch_index"] = index
    summary["run_dir"] = run_dir
    return index, summary


def executed_on_plan_times(result: ExecutionResult) -> dict[str, np.ndarray | bool]:
    """The executed TCP position (m) and acceleration (m/s^2) at the plan's own times.

    The tracking phase is mapped back to plan time through the run's time scaling
    (t_plan = (t - t_start) / factor), so a slowed-down run is compared point for point with
    its plan; the accelerations are the executed ones, in real time. A run stopped by a fault
    holds where it came to rest (position held, zero acceleration) for the rest of the plan,
    and a run that never started stays at the plan's first point.

    Returns
    -------
    dict
        ``"t"`` (n,) s, ``"position"`` (n, 3) m, ``"acceleration"`` (n, 3) m/s^2, and
        ``"tracked"`` (bool): whether any tick was tracked.
    """
    times = np.asarray(result.plan.t, float)
    first = np.asarray(result.plan.position, float)[0]
    pos = np.tile(first, (len(times), 1))
    acc = np.zeros((len(times), 3))
    log = result.log
    track = log.phase_mask("track") if len(log) else np.zeros(0, bool)
    if track.any():
        t = log["t"][track]
        tt = (t - t[0]) / float(result.summary.get("time_scaling") or 1.0)
        for d in range(3):
            pos[:, d] = np.interp(times, tt, log["tcp_pos"][track, d])
            acc[:, d] = np.interp(times, tt, log["tcp_acc"][track, d], right=0.0)
    return {"t": times, "position": pos, "acceleration": acc, "tracked": bool(track.any())}


def crashed_summary(item: Item, exc: BaseException) -> tuple[int, dict]:
    """``(index, summary)`` of an item whose execution raised ``exc`` or whose worker died."""
    return not_run_summary(item, CRASHED, f"{type(exc).__name__}: {exc}")


def not_run_summary(item: Item, status: str, message: str) -> tuple[int, dict]:
    """``(index, summary)`` of an item that gave no executor summary: ``status`` and why."""
    index, plan, settings, run_dir = item
    return index, {"status": status, "complete": False, "message": message,
                   "plan": {"source": plan.source, "n_points": plan.n_points,
                            "duration_s": plan.duration,
                            "oriented": plan.orientation is not None},
                   "seed": settings.seed, "batch_index": index, "run_dir": run_dir}
