"""Where the plans of :func:`scenarios.batch.run_batch` execute: joblib's process pool or Ray.

Both runners yield ``(batch_index, summary)`` pairs as the executions finish, in any order;
the workers run ``fn``, :func:`scenarios.batch.worker.run_item` or
:func:`~scenarios.batch.worker.run_item_with_track`. Ray is imported only when asked for
(:func:`_import_ray`), and :func:`ray_cluster` joins a running cluster for the CLI.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from typing import Any

from executor.status import INTERRUPTED
from scenarios.batch.worker import Item, crashed_summary, not_run_summary, run_item
from scenarios.errors import ScenarioInputError

Worker = Callable[[Item], tuple[int, dict]]


StopFlag = threading.Event


def run_joblib(items: list[Item], jobs: int, stop: StopFlag | None = None,
               fn: Worker = run_item) -> Iterator[tuple[int, dict]]:
    """Run ``items`` in ``jobs`` loky worker processes; a dead worker costs only its item.

    When a worker process dies (SIGKILL, out of memory, a segfault in a native library), loky
    breaks the whole pool and every execution in flight fails with it, without saying whose
    process died. Those items are then executed again one at a time, each in a pool of its own:
    the executions are deterministic, so a healthy one gives the same summary as it would have,
    and the one that kills its worker again becomes a ``"crashed"`` summary. The rest of the
    queue goes on in a fresh pool.

    ``stop`` (set on SIGINT) stops submitting: the items not started yet are not yielded.
    """
    from joblib.externals.loky.process_executor import BrokenProcessPool

    queue = deque(items)
    while queue and not _stopped(stop):
        suspects: list[Item] = []
        pool = _shared_pool(jobs)
        try:
            pending: dict[Future, Item] = {}
            while pending or (queue and not suspects and not _stopped(stop)):
                while queue and len(pending) < jobs and not suspects and not _stopped(stop):
                    item = queue.popleft()
                    pending[pool.submit(fn, item)] = item
                done, _ = _wait(pending, stop)
                for future in done:
                    item = pending.pop(future)
                    try:
                        yield future.result()
                    except BrokenProcessPool:
                        suspects.append(item)
        finally:
            if suspects:
                _POOL.clear()
                pool.shutdown(wait=True, kill_workers=True)
        for item in sorted(suspects, key=lambda it: it[0]):
            yield _run_isolated(item, fn)


#: The process pool of the last batch, reused by the next one of the same size: its workers
#: keep their imports and robot model (starting them costs seconds). Not loky's reusable
#: executor, which joblib's own Parallel shares and expects to have made itself.
_POOL: dict[str, Any] = {}


def _shared_pool(jobs: int) -> Any:
    from joblib.externals.loky import ProcessPoolExecutor

    if _POOL.get("jobs") != jobs:
        if "pool" in _POOL:
            _POOL.pop("pool").shutdown(wait=True)
        _POOL.update(pool=ProcessPoolExecutor(max_workers=jobs), jobs=jobs)
    return _POOL["pool"]


def _run_isolated(item: Item, fn: Worker = run_item) -> tuple[int, dict]:
    """Execute one item in a worker process of its own; its death is a ``"crashed"`` summary."""
    from joblib.externals.loky import ProcessPoolExecutor
    from joblib.externals.loky.process_executor import BrokenProcessPool

    pool = ProcessPoolExecutor(max_workers=1)
    try:
        return pool.submit(fn, item).result()
    except BrokenProcessPool as exc:
        logging.getLogger(__name__).warning("batch item %d: its worker process died (%s)",
                                            item[0], exc)
        return crashed_summary(item, WorkerDied(f"the worker process died: {exc}"))
    finally:
        pool.shutdown(wait=True, kill_workers=True)


def _wait(pending: dict[Future, Item], stop: StopFlag | None) -> tuple[set, set]:
    """Wait for the first of ``pending``; a KeyboardInterrupt here sets ``stop`` and waits on."""
    while True:
        try:
            return wait(pending, return_when=FIRST_COMPLETED)
        except KeyboardInterrupt:
            # The workers got the same SIGINT (one process group): they brake and return
            # "interrupted" summaries, which are collected; nothing new is started.
            if stop is None:
                raise
            stop.set()


def _stopped(stop: StopFlag | None) -> bool:
    return stop is not None and stop.is_set()


class WorkerDied(RuntimeError):
    """The process executing a batch item died before returning its summary."""


def run_ray(items: list[Item], jobs: int, stop: StopFlag | None = None,
            fn: Worker = run_item) -> Iterator[tuple[int, dict]]:
    """Run ``items`` as Ray tasks, ``jobs`` in flight; a dead worker costs only its task."""
    ray = _import_ray()
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(fn)
        pending: dict[Any, Item] = {}
        queue = list(items)
        while pending or (queue and not _stopped(stop)):
            while queue and len(pending) < jobs and not _stopped(stop):
                item = queue.pop(0)
                pending[remote.remote(item)] = item
            done = _ray_wait(ray, pending, stop)
            item = pending.pop(done[0])
            try:
                yield ray.get(done[0])
            except ray.exceptions.TaskCancelledError:
                # Cancelled on SIGINT before it started (a started one brakes and returns).
                yield not_run_summary(item, INTERRUPTED, "not run: the batch was interrupted")
            except ray.exceptions.RayError as exc:
                # The worker died (not an exception of the run, which run_item catches).
                yield crashed_summary(item, exc)
    finally:
        if started:
            ray.shutdown()


def _ray_wait(ray: Any, pending: dict[Any, Item], stop: StopFlag | None) -> list:
    """The first finished of ``pending``; a KeyboardInterrupt here sets ``stop`` and waits on.

    Ray's workers are not in the driver's process group, so the SIGINT is passed on by
    ``ray.cancel``: a running task gets it as a signal, brakes and returns its "interrupted"
    summary (:func:`executor.interrupt.interruptible`), one not started yet is dropped. Leaving
    here instead would shut Ray down under the running ones, their run folders left staged.
    """
    while True:
        try:
            return ray.wait(list(pending), num_returns=1)[0]
        except KeyboardInterrupt:
            if stop is None:
                raise
            if not stop.is_set():  # once: a second interrupt would abandon the braking runs
                for ref in pending:
                    ray.cancel(ref)
            stop.set()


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
