"""Batch rollouts: execute many Cartesian plans in parallel (joblib) or on a Ray cluster.

:func:`run_batch` runs every plan through :func:`executor.execution.execute` and returns one summary
dict per plan, in input order, whatever the backend and the number of jobs:

``"serial"``
    In this process, one plan after the other.
``"joblib"``
    joblib's process pool (loky); ``jobs=1`` runs in this process.
``"ray"``
    Ray tasks, at most ``jobs`` in flight. An already initialized Ray (``ray.init(address=...)``
    to join a cluster) is used as is; otherwise a local instance with ``jobs`` CPUs is started
    for the batch and shut down after it.

Each execution is a pure function of its plan and settings (the simulator, the QP and ruckig are
deterministic), so the summaries do not depend on the backend or the number of jobs, except for
the wall-clock measurements listed in :data:`scenarios.batch.tables.TIMING_KEYS`. A plan that
faults yields the executor's fault summary; one whose execution raises yields a ``"crashed"``
summary with the exception's message: neither stops the batch.

``python -m scenarios batch PLAN_FILES... --jobs 2 --backend joblib --out DIR`` writes one run
folder per plan and ``DIR/batch.parquet`` and ``DIR/batch.csv``, one row per plan.

The function every worker runs is :func:`scenarios.batch.worker.run_item`, the backends'
runners are in :mod:`scenarios.batch.backends` and the summary tables in
:mod:`scenarios.batch.tables`.
"""

from __future__ import annotations

import dataclasses
import os
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from executor.errors import PlanError
from executor.plan import Plan, load_plan
from executor.runfolder import open_run_folder
from executor.settings import ExecutorSettings
from executor.status import INTERRUPTED
from scenarios.batch.backends import run_joblib, run_ray
from scenarios.batch.tables import write_batch_table
from scenarios.batch.worker import Item, not_run_summary, run_item, run_item_with_track
from scenarios.errors import ScenarioInputError

BACKENDS = ("joblib", "ray", "serial")


def run_batch(plans: Sequence[Plan | str | Path],
              settings: ExecutorSettings | Sequence[ExecutorSettings] | None = None,
              jobs: int = 1, backend: str = "joblib", out_dir: str | Path | None = None,
              progress: bool = True, *, spawn_seeds: bool = True,
              overwrite: bool = False, keep_track: bool = False,
              desc: str = "batch") -> list[dict]:
    """Execute plans in parallel and return their summaries in input order.

    Parameters
    ----------
    plans : sequence of Plan or path-like
        Plans, or plan files (``.csv``/``.npz``, see :func:`executor.plan.load_plan`), all
        loaded before anything runs.
    settings : ExecutorSettings or sequence of ExecutorSettings, optional
        One configuration for every plan, or one per plan; default ``ExecutorSettings()``.
    jobs : int
        Executions in parallel (``-1``: one per CPU of this machine).
    backend : {"joblib", "ray", "serial"}
        Where the executions run (see the module docstring).
    out_dir : path-like, optional
        If given, the batch folder: plan ``i`` writes its run folder to
        ``out_dir / f"run_{i:04d}"`` and the batch ``batch.parquet`` and ``batch.csv``
        (:func:`scenarios.batch.tables.write_batch_table`). The folder follows the executor's
        run-folder rules (:mod:`executor.runfolder`): written in the staged sibling
        ``out_dir.incomplete`` and swapped in once the table is written, so a killed batch leaves
        the earlier one intact.
    progress : bool
        Show a progress bar (tqdm, on stderr).
    spawn_seeds : bool
        Give plan ``i`` the seed ``SeedSequence(seed, spawn_key=(i,))`` derived from its
        settings' seed, so rollouts with measurement noise are independent yet reproducible;
        False keeps every plan on its settings' own seed (common random numbers).
    overwrite : bool
        Replace ``out_dir`` wholesale even if it holds files no run wrote.
    keep_track : bool
        Add each summary's ``"track"``: the executed TCP position and acceleration at the
        plan's own times (:func:`scenarios.batch.worker.executed_on_plan_times`; arrays, not
        JSON), for experiments that score what the arm did.
    desc : str
        Label of the progress bar.

    Returns
    -------
    list of dict
        The executor's summary of each plan (``status``, ``tracking_rms_mm``, ``executed_msa``,
        ...), plus ``batch_index`` and ``run_dir`` (None without ``out_dir``). An item whose
        execution raised or whose worker process died has status ``"crashed"``; on SIGINT the
        running items brake (status ``"interrupted"``) and the items not started yet have status
        ``"interrupted"`` with ``complete`` False; the table is written either way.

    Raises
    ------
    ScenarioInputError
        On an unknown backend, a bad ``jobs``, settings that are not ExecutorSettings or whose
        number does not match the plans, or Ray missing for ``backend="ray"``.
    executor.errors.PlanError
        If a plan file is missing or malformed, or an item is not a plan.
    executor.errors.RunFolderError
        If ``out_dir`` is a file or holds foreign files (and not ``overwrite``);
        :class:`~executor.errors.RunFolderBusyError` if another process writes it.
    """
    if backend not in BACKENDS:
        raise ScenarioInputError(f"unknown backend {backend!r}; choose one of "
                                 f"{', '.join(BACKENDS)}")
    jobs = check_jobs(jobs)
    if isinstance(plans, Plan | str | os.PathLike):
        raise ScenarioInputError("plans must be a sequence of plans or plan files; wrap a "
                                 "single one in a list")
    plans = [p if isinstance(p, Plan) else _load(p) for p in plans]
    settings_list = _settings_per_plan(settings, len(plans))
    if spawn_seeds:
        settings_list = [dataclasses.replace(s, seed=spawned_seed(s.seed, i))
                         for i, s in enumerate(settings_list)]
    if not plans:
        return []
    if out_dir is None:
        return _execute(plans, settings_list, None, jobs, backend, progress, keep_track, desc)
    with open_run_folder(out_dir, overwrite=overwrite, writer="scenarios.batch") as folder:
        summaries = _execute(plans, settings_list, folder.path, jobs, backend, progress,
                             keep_track, desc)
        target = str(folder.target)
        for s in summaries:
            if s.get("run_dir") is not None:  # where the run folder is once the batch commits
                s["run_dir"] = str(Path(target) / Path(s["run_dir"]).name)
        write_batch_table(summaries, folder.path)
    return summaries


def _execute(plans: list[Plan], settings_list: list[ExecutorSettings], root: Path | None,
             jobs: int, backend: str, progress: bool, keep_track: bool = False,
             desc: str = "batch") -> list[dict]:
    """Every plan's summary, in input order (see :func:`run_batch`)."""
    items = [(i, plan, s, None if root is None else str(root / f"run_{i:04d}"))
             for i, (plan, s) in enumerate(zip(plans, settings_list, strict=True))]
    stop = threading.Event()
    fn = run_item_with_track if keep_track else run_item
    if backend == "joblib" and jobs != 1:
        results = run_joblib(items, jobs, stop, fn)
    elif backend == "ray":
        results = run_ray(items, jobs, stop, fn)
    else:
        results = _run_serial(items, stop, fn)
    summaries: list[dict | None] = [None] * len(items)
    with tqdm(total=len(items), desc=desc, unit="run", disable=not progress) as bar:
        try:
            for index, summary in results:
                summaries[index] = summary
                if summary.get("status") == INTERRUPTED:
                    stop.set()  # SIGINT reached the execution: start nothing more
                bar.update(1)
        except KeyboardInterrupt:  # between two executions: the table is still written
            stop.set()
    for item in items:
        if summaries[item[0]] is None:
            summaries[item[0]] = not_run_summary(
                item, INTERRUPTED, "no summary: the batch was interrupted first")[1]
    return summaries


class BatchInterrupted(KeyboardInterrupt):  # noqa: N818 (a KeyboardInterrupt, as SIGINT)
    """SIGINT interrupted a batch inside an experiment: its running executions were braked,
    and the command ends as interrupted (exit status 1, ``interrupted`` on stderr)."""


def raise_if_interrupted(summaries: Sequence[dict]) -> None:
    """Raise :class:`BatchInterrupted` if SIGINT interrupted the batch of ``summaries``.

    For the experiments, whose tables count faulted rollouts as results: an interrupted
    rollout is not one, so the experiment ends there instead of tabulating it. The ``batch``
    command writes its table instead (every plan's status).
    """
    n = sum(s.get("status") == INTERRUPTED for s in summaries)
    if n:
        raise BatchInterrupted(f"{n} of {len(summaries)} executions interrupted")


def _run_serial(items: list[Item], stop: threading.Event, fn=run_item
                ) -> Iterator[tuple[int, dict]]:
    for item in items:
        if stop.is_set():
            return
        yield fn(item)


def spawned_seed(seed: int, index: int) -> int:
    """The seed of plan ``index`` of a batch: ``SeedSequence(seed, spawn_key=(index,))``.

    The child of a :class:`numpy.random.SeedSequence` depends on its index only, not on the
    size of the batch or the order the plans run in.

    Returns
    -------
    int
        In ``[0, 2**32)``.
    """
    child = np.random.SeedSequence(int(seed), spawn_key=(int(index),))
    return int(child.generate_state(1, dtype=np.uint32)[0])


# -- input checks -----------------------------------------------------------------------------


def check_jobs(jobs: object) -> int:
    """``jobs`` as a number of parallel executions (``-1``: one per CPU).

    Raises
    ------
    ScenarioInputError
        Unless ``jobs`` is a positive integer or -1.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or (
            jobs < 1 and jobs != -1):
        raise ScenarioInputError(f"jobs must be a positive integer or -1 (all CPUs), got "
                                 f"{jobs!r}")
    return int(os.cpu_count() or 1) if jobs == -1 else int(jobs)


def _load(path: object) -> Plan:
    if not isinstance(path, str | os.PathLike):
        raise PlanError(f"a batch item must be an executor.plan.Plan or a plan file path, got "
                        f"{type(path).__name__}")
    return load_plan(path)


def _settings_per_plan(settings: object, n: int) -> list[ExecutorSettings]:
    if settings is None:
        return [ExecutorSettings()] * n
    if isinstance(settings, ExecutorSettings):
        return [settings] * n
    if not isinstance(settings, Sequence) or not all(
            isinstance(s, ExecutorSettings) for s in settings):
        raise ScenarioInputError("settings must be an ExecutorSettings or a sequence of them, "
                                 f"got {type(settings).__name__}")
    if len(settings) != n:
        raise ScenarioInputError(f"got {len(settings)} settings for {n} plans; pass one "
                                 "ExecutorSettings for all or exactly one per plan")
    return list(settings)
