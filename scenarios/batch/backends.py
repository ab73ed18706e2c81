"""Where the plans of :func:`scenarios.batch.run_batch` execute: joblib's process pool or Ray.

Both runners yield ``(batch_index, summary)`` pairs as the executions finish, in any order;
the workers run ``fn``, :func:`scenarios.batch.worker.run_item` or
:func:`~scenarios.batch.worker.run_item_with_track`. Ray is imported only when asked for
(:func:`_import_ray`), and :func:`ray_cluster` joins a running cluster for the CLI.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

from scenarios.batch.worker import Item, crashed_summary, run_item
from scenarios.errors import ScenarioInputError

Worker = Callable[[Item], tuple[int, dict]]


def run_joblib(items: list[Item], jobs: int, fn: Worker = run_item
               ) -> Iterator[tuple[int, dict]]:
    from joblib import Parallel, delayed

    # Unordered: the progress bar advances as runs finish; the index puts them back in order.
    parallel = Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")
    return parallel(delayed(fn)(item) for item in items)


def run_ray(items: list[Item], jobs: int, fn: Worker = run_item
            ) -> Iterator[tuple[int, dict]]:
    ray = _import_ray()
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(fn)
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
                # The worker died (not an exception of the run, which run_item catches).
                yield crashed_summary(item, exc)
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
