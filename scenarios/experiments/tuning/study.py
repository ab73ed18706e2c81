"""Controller tuning: the optuna study, its trials and its Pareto front.

:func:`tune` asks the sampler for settings, executes them in parallel through
:func:`scenarios.batch.run_batch` and tells each trial its two objectives (:data:`OBJECTIVES`)
and its constraints (:func:`tell_summary`); :func:`pareto_front` reads the front back.
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import optuna
from tqdm.auto import tqdm

from executor.errors import ExecutorError
from executor.plan import Plan
from executor.settings import ExecutorSettings
from executor.status import DEVIATED
from scenarios.batch.runner import BACKENDS, check_jobs, run_batch
from scenarios.errors import ScenarioInputError
from scenarios.experiments.tuning.space import default_params, suggest_settings, tuning_settings

OBJECTIVES = ("tracking_rms_mm", "executed_msa")
SAMPLERS = ("tpe", "nsga2")
FAULT_CONSTRAINT, LIMIT_CONSTRAINT = "fault", "limit_violations"
#: A trial whose executed TCP tracked the plan (not the shaped reference) worse than this RMS
#: (mm) is failed, as is one whose status is ``deviated`` (off the plan by more than the
#: settings' ``max_deviation_m``, 5 mm by default): an arm that skips the motion is no
#: controller, however smooth. So no trial of the Pareto front tracks worse than this.
MAX_TRACKING_RMS_MM = 5.0
#: ``user_attrs["status"]`` of a trial that a killed process left RUNNING, failed on resume.
INTERRUPTED = "interrupted"
#: Study attribute: whether the last :func:`tune` session on it ended on SIGINT.
LAST_SESSION_INTERRUPTED = "last_session_interrupted"


def make_sampler(name: str, seed: int) -> optuna.samplers.BaseSampler:
    """A seeded multi-objective sampler: ``"tpe"`` (MOTPE) or ``"nsga2"``.

    TPE learns from a handful of trials; NSGA-II needs generations of ``population_size``
    (here 16) trials and suits long shared studies.
    """
    if name == "tpe":
        # n_startup_trials random trials first; constant_liar keeps parallel asks apart.
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=8,
                                          constant_liar=True)
    if name == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=16)
    raise ScenarioInputError(f"unknown sampler {name!r}; choose one of {', '.join(SAMPLERS)}")


def open_study(storage: str, study_name: str, sampler: optuna.samplers.BaseSampler
               ) -> optuna.Study:
    """Create or load the study ``study_name`` in ``storage`` (two objectives, minimized).

    Raises
    ------
    ScenarioInputError
        If the storage URL cannot be opened or the study has other objectives.
    """
    if storage.startswith("sqlite:///"):
        Path(storage[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
    try:
        # A generous lock timeout: processes sharing one SQLite file take turns writing.
        rdb = optuna.storages.RDBStorage(storage, engine_kwargs={"connect_args": {"timeout": 60}}
                                         if storage.startswith("sqlite") else None)
        with quiet_optuna():
            study = optuna.create_study(storage=rdb, study_name=study_name, sampler=sampler,
                                        directions=["minimize"] * len(OBJECTIVES),
                                        load_if_exists=True)
            study.set_metric_names(list(OBJECTIVES))
    except (ValueError, ImportError, optuna.exceptions.OptunaError) as exc:
        raise ScenarioInputError(f"cannot open study {study_name!r} in "
                                 f"{redacted(storage)!r}: {exc}") from exc
    except Exception as exc:  # SQLAlchemy's errors (bad URL, unreachable database)
        raise ScenarioInputError(f"cannot open storage {redacted(storage)!r}: {exc}") from exc
    return study


def redacted(storage: str) -> str:
    """The storage URL with any password masked, for messages and logs."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        return make_url(storage).render_as_string(hide_password=True)
    except ArgumentError:
        return storage


def tune(plan: Plan, n_trials: int, storage: str, study_name: str = "controller", *,
         seed: int = 0, sampler: str = "tpe", jobs: int = 1, backend: str = "joblib",
         base: ExecutorSettings | None = None, progress: bool = True) -> optuna.Study:
    """Add ``n_trials`` trials to the study and return it.

    Trials run ``jobs`` at a time through :func:`scenarios.batch.run_batch` (ask, execute in
    parallel, tell). Every trial uses ``base``'s seed (common random numbers across trials).

    Parameters
    ----------
    plan : Plan
        The plan every trial executes.
    n_trials : int
        Trials to add, >= 1.
    storage : str
        optuna storage URL, e.g. ``"sqlite:///runs/tune/study.db"``.
    study_name : str
    seed : int
        Seed of the sampler.
    sampler : {"tpe", "nsga2"}
    jobs : int
        Trials executed in parallel.
    backend : {"joblib", "ray", "serial"}
    base : ExecutorSettings, optional
        The settings not searched; default :func:`tuning_settings` ``(seed)``.
    progress : bool
        Show a progress bar over trials.

    Returns
    -------
    optuna.Study

    Raises
    ------
    ScenarioInputError
        On ``n_trials < 1``, an unknown sampler or backend, or a storage that cannot be opened.
    """
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
        raise ScenarioInputError(f"n_trials must be a positive integer, got {n_trials!r}")
    if not isinstance(plan, Plan):
        raise ScenarioInputError(f"plan must be an executor.plan.Plan, got "
                                 f"{type(plan).__name__}; use executor.plan.load_plan(path)")
    if backend not in BACKENDS:
        raise ScenarioInputError(f"unknown backend {backend!r}; choose one of "
                                 f"{', '.join(BACKENDS)}")
    jobs = check_jobs(jobs)
    base = tuning_settings(seed) if base is None else base
    study = open_study(storage, study_name, make_sampler(sampler, seed))
    fail_interrupted_trials(study)
    # A resumed study's sampler is seeded from the number of trials it holds: the same seed
    # again would propose the parameter sets of the first session once more.
    study.sampler = make_sampler(sampler, resumed_seed(seed, len(study.trials)))
    if not study.trials:
        study.enqueue_trial(default_params(base), user_attrs={"defaults": True})
    study.set_user_attr(LAST_SESSION_INTERRUPTED, False)
    try:
        _add_trials(study, plan, n_trials, base, jobs, backend, progress)
    except KeyboardInterrupt:
        # SIGINT outside an execution (asking the sampler, preparing a batch): the trials this
        # process holds are failed as interrupted, and the caller still writes the report.
        fail_own_running_trials(study)
        study.set_user_attr(LAST_SESSION_INTERRUPTED, True)
    return study


def _add_trials(study: optuna.Study, plan: Plan, n_trials: int, base: ExecutorSettings,
                jobs: int, backend: str, progress: bool) -> None:
    """Ask, execute and tell ``n_trials`` trials, ``jobs`` at a time; stop after a SIGINT
    that reached an execution (its trial is told as interrupted)."""
    with quiet_optuna(), tqdm(total=n_trials, desc="tune", unit="trial",
                               disable=not progress) as bar:
        done = 0
        while done < n_trials:
            k = min(jobs, n_trials - done)
            trials, settings = [], []
            for _ in range(k):
                trial = study.ask()
                trial.set_user_attr("host", socket.gethostname())
                trial.set_user_attr("pid", os.getpid())
                try:
                    settings.append(suggest_settings(trial, base))
                    trials.append(trial)
                except ExecutorError as exc:
                    trial.set_user_attr("status", "invalid_settings")
                    trial.set_user_attr("message", str(exc))
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
                    done += 1
                    bar.update(1)
            summaries = run_batch([plan] * len(trials), settings, jobs=jobs, backend=backend,
                                  progress=False, spawn_seeds=False)
            for trial, summary in zip(trials, summaries, strict=True):
                tell_summary(study, trial, summary)
                done += 1
                bar.update(1)
            front = pareto_front(study)
            bar.set_postfix(front=len(front))
            if any(s["status"] == INTERRUPTED for s in summaries):
                # SIGINT: the interrupted trials are failed, the study is kept; the command
                # line exits with the interrupted status.
                study.set_user_attr(LAST_SESSION_INTERRUPTED, True)
                break


def resumed_seed(seed: int, n_trials: int) -> int:
    """The sampler's seed for a study holding ``n_trials``: ``seed`` itself for a new one.

    ``SeedSequence((seed, n_trials))`` otherwise, so every resumption draws new proposals,
    reproducibly.
    """
    if n_trials == 0:
        return int(seed)
    return int(np.random.SeedSequence((int(seed), int(n_trials))).generate_state(1)[0])


def fail_interrupted_trials(study: optuna.Study) -> list[int]:
    """Fail the trials that a killed process of this machine left RUNNING; their numbers.

    A trial records the host and process that asked for it; one still RUNNING whose process
    is gone was interrupted (SIGKILL, a crash, a lost machine) and would stay RUNNING forever.
    It is told FAIL and its number joins the study's ``user_attrs["interrupted_trials"]``
    (a finished trial's attributes cannot change), which the report lists. Trials of live
    processes and of other hosts (a shared storage) are left alone.
    """
    return _fail_running(study, lambda pid: not _alive(pid))


def fail_own_running_trials(study: optuna.Study) -> list[int]:
    """Fail the trials this process left RUNNING (a SIGINT between ask and tell); their
    numbers, added to the study's ``user_attrs["interrupted_trials"]`` as above."""
    return _fail_running(study, lambda pid: pid == os.getpid())


def _fail_running(study: optuna.Study, interrupted: Callable[[object], bool]) -> list[int]:
    """Fail this host's RUNNING trials whose process id ``interrupted(pid)`` accepts."""
    failed = []
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        attrs = trial.user_attrs
        if attrs.get("host") == socket.gethostname() and interrupted(attrs.get("pid")):
            study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
            failed.append(trial.number)
    if failed:
        known = list(study.user_attrs.get("interrupted_trials", []))
        study.set_user_attr("interrupted_trials", sorted(set(known) | set(failed)))
    return failed


def _alive(pid: object) -> bool:
    if not isinstance(pid, int):
        return False
    try:
        os.kill(pid, 0)  # signal 0: does the process exist?
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, as another user's
        return True
    return True


def tell_summary(study: optuna.Study, trial: optuna.trial.Trial, summary: dict) -> None:
    """Report one execution summary of ``trial`` to the study.

    A complete run gives the two objectives, both measured against the plan (the executor's
    ``tracking_rms_mm`` is ``|tcp - plan|``, not the distance to the shaped reference), and
    the constraints ``fault`` (1 if it stopped on a fault) and ``limit_violations`` (ticks
    over a limit), both feasible at 0. Told as failed: a run that tracked nothing, one
    interrupted, and one that did not follow the plan (status ``deviated`` or tracking RMS
    over :data:`MAX_TRACKING_RMS_MM`, ``user_attrs["pruned"]`` says so). ``status``,
    ``message`` and a few metrics are kept as user attributes.
    """
    status = summary["status"]
    trial.set_user_attr("status", status)
    for key in ("tracking_max_mm", "planned_msa", "shaped_msa", "joint_acc_peak_ratio",
                "torque_peak_ratio", "shaper_limited_ticks", "n_limit_violations"):
        if summary.get(key) is not None:
            trial.set_user_attr(key, summary[key])
    if status != "ok":
        trial.set_user_attr("message", summary.get("message", ""))
    values = [summary.get(k) for k in OBJECTIVES]
    if any(v is None or not math.isfinite(v) for v in values) or status == INTERRUPTED:
        # Nothing was tracked (the plan's start is out of reach, or the run crashed), or the
        # run was cut short by SIGINT.
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        if status == INTERRUPTED:
            known = list(study.user_attrs.get("interrupted_trials", []))
            study.set_user_attr("interrupted_trials", sorted({*known, trial.number}))
        return
    if status == DEVIATED or values[0] > MAX_TRACKING_RMS_MM:
        # The arm did not follow the plan in time: pruned, whatever its MSA.
        trial.set_user_attr("pruned", f"tracking against the plan: RMS {values[0]:.3g} mm "
                            f"(bound {MAX_TRACKING_RMS_MM:g} mm), status {status}")
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        return
    # A run stopped on a fault still measured what it tracked; told as infeasible rather than
    # failed, it teaches the sampler where faults are (optuna ignores failed trials).
    trial.set_constraint(FAULT_CONSTRAINT, 0.0 if status == "ok" else 1.0)
    trial.set_constraint(LIMIT_CONSTRAINT, float(summary.get("n_limit_violations", 0)))
    study.tell(trial, values)


def pareto_front(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    """Feasible complete trials no other feasible trial dominates, by tracking error."""
    return sorted(study.best_trials, key=lambda t: tuple(t.values))


@contextlib.contextmanager
def quiet_optuna() -> Iterator[None]:
    """No per-trial log lines (the progress bar says enough), no experimental-API warnings."""
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            yield
    finally:
        optuna.logging.set_verbosity(verbosity)
