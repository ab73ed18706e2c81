"""Executing a Cartesian plan on the simulated Panda: :func:`execute` and its result.

One run: check the settings and the run's size (before anything is allocated), lock and stage
the run folder (:mod:`executor.runfolder`), prepare the reference (:mod:`executor.prepare`),
build the plant, the estimator, the controller and the shaper, run the loop
(:mod:`executor.loop`) with SIGINT/SIGTERM turned into a braked stop, then write the log, the
plots and the summary and swap the folder in.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from controllers.diffik_fused import FusedDiffIKController
from controllers.panda import PandaModel
from executor.errors import PlanError, SettingsError
from executor.faults import Fault
from executor.interrupt import interruptible
from executor.loop import CHUNK_TICKS, ControlLoop, run_control_loop
from executor.plan import Plan, SampledPlan
from executor.plant import Plant
from executor.plants import controller_deficit_step, controller_model, make_plant
from executor.prepare import RunSetup, check_run_size, prepare_run
from executor.reference_pipelined import describe_reference
from executor.runfolder import RunFolder, open_run_folder
from executor.runlog import LOG_FILE, LogParts, RunLog, RunRecorder, write_json, write_log
from executor.sensing import make_estimator
from executor.settings import ExecutorSettings
from executor.shaping import CartesianShaper
from executor.shaping_batched import BatchedShaper
from executor.status import CRASHED, INCOMPLETE, OK
from executor.summary import summarize

logger = logging.getLogger(__name__)

#: Where a run gets its plant: ``plants(settings, robot)``, a context manager yielding it.
PlantSource = Callable[[ExecutorSettings, PandaModel], AbstractContextManager[Plant]]


@dataclass
class ExecutionResult:
    """The outcome of one execution.

    Attributes
    ----------
    summary : dict
        The metrics of ``summary.json`` (status, tracking, deviation, MSA, limits, timing,
        units).
    log : RunLog
        The per-tick arrays (``log["tcp_pos"]`` (n, 3), ...; ``log.to_frame()``).
    plan : Plan
        The plan as given.
    reference : SampledPlan or None
        The time-scaled reference on the control grid (None if the run never started).
    out_dir : pathlib.Path or None
        The run folder, if one was written.
    cpu_s : dict
        The run's CPU time (s): ``"loop"`` (the loop's process), ``"reference_worker"`` (the
        process that computed the chain shaper -> QP, 0 if none did; None if it could not be
        read) and ``"total"`` (both: the summary's ``cpu_time_s``).
    """

    summary: dict
    log: RunLog
    plan: Plan
    reference: SampledPlan | None
    out_dir: Path | None = None
    cpu_s: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        """"ok", "deviated", "interrupted" or the fault's name (:mod:`executor.status`)."""
        return self.summary["status"]

    @property
    def ok(self) -> bool:
        """True if the plan was executed to its end, on the plan, without a fault."""
        return self.status == OK


def execute(plan: Plan, settings: ExecutorSettings | None = None,
            out_dir: str | Path | RunFolder | None = None, *, robot: PandaModel | None = None,
            overwrite: bool = False, plants: PlantSource | None = None) -> ExecutionResult:
    """Execute a Cartesian plan on the simulated Panda and measure how it went.

    Parameters
    ----------
    plan : Plan
        TCP positions (and optionally orientations) over time, in the base frame.
    settings : ExecutorSettings, optional
        Defaults: 1 kHz, DAQP, headless, seed 0.
    out_dir : str, pathlib.Path or RunFolder, optional
        Run folder to write (``log.parquet``, ``summary.json``, ``plan.csv``, plots), by the
        rules of :mod:`executor.runfolder`; None writes nothing, for batches of rollouts. An
        open :class:`~executor.runfolder.RunFolder` is written into and left for the caller to
        commit (to add its own files first).
    robot : PandaModel, optional
        A model to reuse across calls (loading one takes tens of ms).
    overwrite : bool
        Replace ``out_dir`` wholesale even if it holds files no run wrote.
    plants : callable, optional
        Where the run's plant comes from (default :func:`executor.plants.make_plant`, built
        and closed by this run); :class:`executor.reuse.RolloutSession` passes one that keeps
        its plant for the next run.

    Returns
    -------
    ExecutionResult
        ``status`` is "ok", "deviated", "interrupted" or the fault that stopped the arm:
        faults are results, not exceptions.

    Raises
    ------
    PlanError
        If ``plan`` is not a :class:`Plan`, or is too long (``max_plan_duration_s``,
        ``max_log_mb``).
    SettingsError
        On invalid settings.
    RunFolderError
        If ``out_dir`` names a file, holds foreign files (without ``overwrite``) or is being
        written by another process.
    SimulationError
        If the simulator cannot be set up.
    """
    if not isinstance(plan, Plan):
        raise PlanError(f"execute() needs an executor.plan.Plan, got {type(plan).__name__}; "
                        "build one with Plan(t, position) or load_plan(path)")
    settings = ExecutorSettings() if settings is None else settings
    if not isinstance(settings, ExecutorSettings):
        raise SettingsError(f"settings must be ExecutorSettings, got {type(settings).__name__}")
    ik_settings = settings.ik_settings()
    check_run_size(plan, settings)  # refuse a days-long plan before touching anything
    robot = controller_model(settings, robot)
    own_folder = not isinstance(out_dir, RunFolder)
    folder = (None if out_dir is None else out_dir if not own_folder
              else open_run_folder(out_dir, overwrite=overwrite))
    recorder, setup = RunRecorder(0), None
    with interruptible() as interrupt:
        try:
            if folder is not None:
                write_json(folder.path / "summary.json", {
                    "status": INCOMPLETE, "complete": False, "settings": settings.as_dict()})
                plan.to_csv(folder.path / "plan.csv")
            try:
                setup = prepare_run(plan, settings, robot)
            except Fault as fault:
                # The plan's first point is out of reach: the arm is never moved.
                result = _conclude(plan, settings, None, recorder.log(), fault, {}, folder)
            else:
                recorder = RunRecorder(setup.capacity)
                result = _run(plan, settings, setup, recorder, ik_settings, folder, interrupt,
                              make_plant if plants is None else plants)
        except BaseException as exc:
            if folder is not None:
                _write_crashed(folder, recorder, settings, exc)
                if own_folder:
                    logger.error("%s: the run raised; its partial output is in %s", plan.source,
                                 folder.abandon())
            raise
    if folder is not None and own_folder:
        folder.commit()
    return result


def _run(plan: Plan, settings: ExecutorSettings, setup: RunSetup, recorder: RunRecorder,
         ik_settings, folder: RunFolder | None, interrupt, plants: PlantSource
         ) -> ExecutionResult:
    if setup.unreachable_at_s is not None:
        logger.warning("%s: IK finds no configuration from t = %.3f s of the plan on; the run "
                       "will stop there", plan.source, setup.unreachable_at_s)
    if setup.scaling.factor > 1.0:
        logger.warning("%s: %s", plan.source, setup.scaling.describe())
    robot = setup.robot
    with plants(settings, robot) as plant:
        estimator = make_estimator(settings.measurement_noise_std, settings.estimator_accel_std,
                                   settings.dt, np.random.default_rng(settings.seed), robot.nq,
                                   controller_deficit_step(settings))
        controller = FusedDiffIKController(robot, ik_settings)
        # Open loop, so computed a batch of ticks ahead (executor.shaping_batched).
        shaper = BatchedShaper(CartesianShaper(setup.reference, setup.cartesian,
                                               settings.junction_fraction))
        parts = None if folder is None else LogParts(folder.path)
        loop = ControlLoop(setup, plant, estimator, controller, shaper, recorder, settings,
                           interrupt, parts)
        fault = run_control_loop(loop)
        description = plant.description
    # The run's CPU time is the loop's process's and, where the chain ran in a worker process,
    # the worker's (the summary's cpu_time_s; the split in the result's cpu_s).
    reference = describe_reference(loop.chain)
    worker_cpu = reference.pop("worker_cpu_s")
    cpu = {"loop": loop.cpu_s, "reference_worker": worker_cpu,
           "total": loop.cpu_s + (worker_cpu or 0.0)}
    extra = {"wall_s": loop.wall_s, "cpu_s": cpu["total"],
             "shaper_limited_ticks": shaper.n_limited, "shaper_junctions": shaper.n_junctions,
             "brake_fraction": loop.brake.fraction if fault is not None else None,
             "plant": description, "estimator": _describe(estimator), "reference": reference}
    result = _conclude(plan, settings, setup, recorder.log(), fault, extra, folder, parts)
    result.cpu_s = cpu
    return result


def _describe(estimator) -> dict:
    gain = getattr(estimator, "gain", None)
    if gain is None:
        return {"kind": "ideal"}
    return {"kind": "kalman", "gain_q": gain[0], "gain_dq": gain[1]}


def _conclude(plan: Plan, settings: ExecutorSettings, setup: RunSetup | None, log: RunLog,
              fault: Fault | None, extra: dict, folder: RunFolder | None,
              parts: LogParts | None = None) -> ExecutionResult:
    summary = summarize(plan, settings, setup, log, fault, extra)
    if folder is not None:
        write_log(folder.path / LOG_FILE, log, complete=True, row_group=CHUNK_TICKS)
        if parts is not None:
            parts.remove()
        if settings.plots and setup is not None and len(log) > 0:
            from executor.plots import write_plots

            write_plots(folder.path, log, summary, setup.robot.limits)
        write_json(folder.path / "summary.json", summary)
    if fault is not None:
        logger.warning("%s: stopped on %s: %s", plan.source, fault.kind, fault.message)
    elif summary["status"] != OK:
        logger.warning("%s: %s: %s", plan.source, summary["status"], summary["message"])
    return ExecutionResult(summary, log, plan, None if setup is None else setup.reference,
                           None if folder is None else folder.target)


def _write_crashed(folder: RunFolder, rec: RunRecorder, settings: ExecutorSettings,
                   exc: BaseException) -> None:
    """Leave a crashed run's staged folder readable and marked incomplete."""
    message = f"{type(exc).__name__}: {exc}"
    try:
        write_log(folder.path / LOG_FILE, rec.log(0, rec.n_completed), complete=False)
        write_json(folder.path / "summary.json", {
            "status": CRASHED, "complete": False, "message": message,
            "n_ticks": rec.n_completed, "settings": settings.as_dict()})
    except Exception:  # the original exception matters more than a failed post-mortem
        write_json(folder.path / "summary.json", {"status": CRASHED, "complete": False,
                                                  "message": message})


__all__ = ["ExecutionResult", "execute"]
