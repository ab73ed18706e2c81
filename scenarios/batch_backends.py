"""Where the plans of :func:`scenarios.batch.run_batch` execute: joblib's process pool or Ray.

Both runners yield ``(batch_index, summary)`` pairs as the executions finish, in any order;
the worker function is :func:`scenarios.batch._run_item`, looked up in the importable module so
that it is found also when ``scenarios.batch`` runs as ``__main__``. Ray is imported only when
asked for (:func:`_import_ray`), and :func:`ray_cluster` joins a running cluster for the CLI.
"""

from __future__ import annotations

import contextlib
import importlib
from collections.abc import Iterator
from typing import Any

from executor.plan import Plan
from executor.settings import ExecutorSettings
from scenarios.errors import ScenarioInputError

CRASHED = "crashed"

# One work item: (index in the batch, plan, settings, run folder or None).
Item = tuple[int, Plan, ExecutorSettings, str | None]


def _worker_function() -> Any:
    """:func:`scenarios.batch._run_item` of the importable module, also when that file runs as
    ``__main__`` (worker processes can import ``scenarios.batch``, not the launcher's
    ``__main__``)."""
    return importlib.import_module("scenarios.batch")._run_item


def run_joblib(items: list[Item], jobs: int) -> Iterator[tuple[int, dict]]:
    from joblib import Parallel, delayed

    # Unordered: the progress bar advances as runs finish; the index puts them back in order.
    parallel = Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")
    run = _worker_function()
    return parallel(delayed(run)(item) for item in items)


def run_ray(items: list[Item], jobs: int) -> Iterator[tuple[int, dict]]:
    ray = _import_ray()
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(_worker_function())
        pending: dict[Any, Item] = {}
        queue = list(items)
        while queue or pending:
            while queue and len(pending) < jobs:
                item = queue.pop(0)
                pending[remote.remote(item)] = item
            done, _ = ray.wait(list(pending), num_returns=1)
            item = pending.pop(done[0])
            try:
                yield ray.get(done[0])
            except ray.exceptions.RayError as exc:
                # The worker died (not an exception of the run, which _run_item catches).
                yield _crashed_by_ray(item, exc)
    finally:
        if started:
            ray.shutdown()


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ScenarioInputError("backend='ray' needs Ray: pip install 'ray>=2.9' (or the "
                                 "project's [cluster] extra)") from exc
    return ray


def _crashed_by_ray(item: Item, exc: Exception) -> tuple[int, dict]:
    index, plan, settings, run_dir = item
    return index, {"status": CRASHED, "complete": False,
                   "message": f"{type(exc).__name__}: {exc}",
                   "plan": {"source": plan.source, "n_points": plan.n_points,
                            "duration_s": plan.duration,
                            "oriented": plan.orientation is not None},
                   "seed": settings.seed, "batch_index": index, "run_dir": run_dir}


@contextlib.contextmanager
def ray_cluster(address: str | None) -> Iterator[None]:
    """Connected to the Ray cluster at ``address`` for the duration (nothing if None)."""
    if address is None:
        yield
        return
    ray = _import_ray()
    ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        yield
    finally:
        ray.shutdown()
