"""One item of a batch executed in a worker: :func:`run_item`, the function every backend runs.

It lives in its own importable module, so joblib's and Ray's workers find it by name whatever
module the launching process runs as ``__main__``.
"""

from __future__ import annotations

import functools
import logging
import os
import signal

from controllers.panda import PandaModel
from executor.execution import execute
from executor.plan import Plan
from executor.settings import ExecutorSettings

CRASHED = "crashed"
#: Test hook: a worker whose plan's ``source`` contains this variable's value kills its own
#: process with SIGKILL before executing it (how the tests show that a dead worker costs only
#: its item). Read in the worker, so it needs to be set before the batch starts.
KILL_HOOK_ENV = "SCENARIOS_BATCH_TEST_KILL_SOURCE"

#: One work item: (index in the batch, plan, settings, run folder or None).
Item = tuple[int, Plan, ExecutorSettings, str | None]


@functools.cache
def _robot() -> PandaModel:
    """One Pinocchio model per worker process (loading one takes tens of ms)."""
    return PandaModel()


def run_item(item: Item) -> tuple[int, dict]:
    """Execute one plan; an exception becomes a ``"crashed"`` summary, never escapes."""
    index, plan, settings, run_dir = item
    hook = os.environ.get(KILL_HOOK_ENV)
    if hook and hook in plan.source:
        os.kill(os.getpid(), signal.SIGKILL)
    try:
        summary = dict(execute(plan, settings, run_dir, robot=_robot()).summary)
    except Exception as exc:  # one broken execution must not take the batch down with it
        logging.getLogger(__name__).warning("%s: execution raised %s: %s", plan.source,
                                            type(exc).__name__, exc)
        return crashed_summary(item, exc)
    summary["batch_index"] = index
    summary["run_dir"] = run_dir
    return index, summary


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
