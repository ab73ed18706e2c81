"""Controller tuning: a multi-objective optuna search trading tracking error against smoothness.

Each trial executes one plan with controller settings drawn from :data:`SEARCH_SPACE` (the
differential-IK task gains, damping and posture weight, the computed-torque gains, the Cartesian
shaping limits) and reports two objectives, both minimized:

``tracking_rms_mm``
    RMS distance between the executed TCP and the plan (mm);
``executed_msa``
    mean squared Cartesian acceleration of the executed TCP (m^2/s^4, paper Sect. 4).

Lower shaping limits make the executed motion smoother but let it lag behind the plan, so the
two objectives conflict and the answer is a Pareto front, not a single best trial. Trials run
with the executor's time scaling off: with it on, a low limit would slow the whole plan down,
which lowers both objectives at the cost of a duration neither of them measures. A trial with
a fault or a limit violation is infeasible (optuna constraints), which teaches the sampler to
avoid such settings; one that tracked nothing (its start out of reach) is marked failed. The
controller's default settings are enqueued as the first trial of a new study, so the front can
be compared with them.

The study lives in an optuna storage (default ``sqlite:///runs/tune/study.db``): several
processes or machines given the same ``--storage`` URL and ``--study-name`` share one study
(give each its own ``--seed``). ``python -m scenarios.tune --trials N --out DIR`` prints the
front and writes ``DIR/pareto.json`` and ``DIR/pareto.png``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import math
import sys
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna
from tqdm.auto import tqdm

from controllers.diffik import IKSettings
from controllers.panda import PandaLimits
from executor.errors import ExecutorError
from executor.loop import ExecutorSettings
from executor.plan import Plan, load_plan
from scenarios.batch import BACKENDS, check_jobs, run_batch
from scenarios.errors import ScenarioInputError

OBJECTIVES = ("tracking_rms_mm", "executed_msa")
SAMPLERS = ("tpe", "nsga2")
DEFAULT_PLAN = Path(__file__).resolve().parents[1] / "plans" / "circle.csv"
DEFAULT_OUT = Path("runs") / "tune"
FAULT_CONSTRAINT, LIMIT_CONSTRAINT = "fault", "limit_violations"
EXIT_OK, EXIT_BAD_INPUT = 0, 2


@dataclass(frozen=True)
class Knob:
    """One searched setting.

    Attributes
    ----------
    name : str
        optuna parameter name; an :class:`ExecutorSettings` field, ``"ik.<field>"`` for an
        :class:`~controllers.diffik.IKSettings` field, or ``"damping_ratio"`` (see
        :func:`settings_from_params`).
    low, high : float
        Search range, in the setting's unit.
    log : bool
        Sample uniformly in log space (scale parameters spanning decades).
    """

    name: str
    low: float
    high: float
    log: bool = True


SEARCH_SPACE: tuple[Knob, ...] = (
    Knob("ik.position_gain", 5.0, 500.0),  # 1/s, below 1/dt at 1 kHz
    Knob("ik.orientation_gain", 5.0, 500.0),  # 1/s
    Knob("ik.damping", 1e-8, 1e-2),  # Levenberg-Marquardt, relative to translation rows
    Knob("ik.posture_weight", 1e-6, 1e-1),  # relative to translation rows
    Knob("kp", 100.0, 4000.0),  # computed-torque stiffness, 1/s^2
    Knob("damping_ratio", 0.5, 1.5, log=False),  # kd = 2 damping_ratio sqrt(kp)
    # Shaping limits from well below a slow plan's peaks up to the Panda's own (m/s, m/s^2,
    # m/s^3): only the lower part of each range changes anything.
    Knob("cartesian_v_max", 0.01, 1.7),
    Knob("cartesian_a_max", 0.01, 13.0),
    Knob("cartesian_j_max", 0.1, 6500.0),
)


def default_params(settings: ExecutorSettings | None = None) -> dict[str, float]:
    """The parameters of :data:`SEARCH_SPACE` that reproduce ``settings`` (default: defaults).

    Cartesian limits left at None (the robot's) are given the robot's values.

    Raises
    ------
    ScenarioInputError
        If ``settings.kp`` is 0 (no damping ratio).
    """
    settings = ExecutorSettings() if settings is None else settings
    if settings.kp <= 0:
        raise ScenarioInputError("the damping ratio of kd needs kp > 0, got kp = "
                                 f"{settings.kp}")
    ik = IKSettings(**settings.ik)
    robot_limits = {f.name: f.default for f in dataclasses.fields(PandaLimits)
                    if f.name.startswith("cartesian_")}
    params = {}
    for knob in SEARCH_SPACE:
        if knob.name == "damping_ratio":
            value = settings.kd / (2.0 * math.sqrt(settings.kp))
        elif knob.name.startswith("ik."):
            value = getattr(ik, knob.name[3:])
        else:
            value = getattr(settings, knob.name)
            if value is None:
                value = robot_limits[knob.name]
        params[knob.name] = float(value)
    return params


def settings_from_params(params: Mapping[str, float], base: ExecutorSettings) -> ExecutorSettings:
    """Executor settings with the searched values of ``params`` replacing those of ``base``.

    ``ik.<field>`` sets a field of ``base.ik``; ``damping_ratio`` sets the computed-torque
    damping ``kd = 2 damping_ratio sqrt(kp)`` (1 is critically damped); other names are
    :class:`ExecutorSettings` fields.

    Parameters
    ----------
    params : mapping of str to float
        One value per :data:`SEARCH_SPACE` knob.
    base : ExecutorSettings
        Everything not searched.

    Returns
    -------
    ExecutorSettings

    Raises
    ------
    ScenarioInputError
        If a knob is missing or unknown.
    executor.errors.SettingsError
        If a value is out of the executor's range.
    """
    names = {k.name for k in SEARCH_SPACE}
    if set(params) != names:
        raise ScenarioInputError(f"params must set exactly the knobs {sorted(names)}; missing "
                                 f"{sorted(names - set(params))}, unknown "
                                 f"{sorted(set(params) - names)}")
    ik = dict(base.ik)
    fields: dict[str, Any] = {}
    for name, value in params.items():
        if name.startswith("ik."):
            ik[name[3:]] = float(value)
        elif name != "damping_ratio":
            fields[name] = float(value)
    kp = fields.get("kp", base.kp)
    fields["kd"] = 2.0 * float(params["damping_ratio"]) * math.sqrt(kp)
    return dataclasses.replace(base, ik=ik, **fields)


def suggest_settings(trial: optuna.trial.BaseTrial, base: ExecutorSettings) -> ExecutorSettings:
    """Draw every knob of :data:`SEARCH_SPACE` for ``trial`` and build its settings."""
    params = {k.name: trial.suggest_float(k.name, k.low, k.high, log=k.log)
              for k in SEARCH_SPACE}
    return settings_from_params(params, base)


def tuning_settings(seed: int = 0, **overrides: Any) -> ExecutorSettings:
    """The fixed part of every trial's settings: no time scaling, no plots, ``seed``."""
    return ExecutorSettings(**{"seed": seed, "time_scaling": False, "plots": False,
                               **overrides})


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
        with _quiet_optuna():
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
    if not study.trials:
        study.enqueue_trial(default_params(base), user_attrs={"defaults": True})
    with _quiet_optuna(), tqdm(total=n_trials, desc="tune", unit="trial",
                               disable=not progress) as bar:
        done = 0
        while done < n_trials:
            k = min(jobs, n_trials - done)
            trials, settings = [], []
            for _ in range(k):
                trial = study.ask()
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
    return study


def tell_summary(study: optuna.Study, trial: optuna.trial.Trial, summary: dict) -> None:
    """Report one execution summary of ``trial`` to the study.

    A complete run gives the two objectives and the constraints ``fault`` (1 if it stopped on
    a fault) and ``limit_violations`` (ticks over a limit), both feasible at 0; a run that
    tracked nothing is told as failed. ``status``, ``message`` and a few metrics are kept as
    user attributes.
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
    if any(v is None or not math.isfinite(v) for v in values):
        # Nothing was tracked (the plan's start is out of reach, or the run crashed).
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


def report(study: optuna.Study, out_dir: str | Path, plan: Plan | None = None) -> dict:
    """Write ``pareto.json`` and ``pareto.png`` (optuna's Pareto-front plot) into ``out_dir``.

    Returns
    -------
    dict
        The content of ``pareto.json``: counts, the defaults trial and the front, each entry
        with its objectives, parameters and the settings they give (``settings_from_params``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    states = optuna.trial.TrialState
    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == states.COMPLETE]
    front = pareto_front(study)
    front_numbers = {t.number for t in front}
    defaults = next((t for t in trials if t.user_attrs.get("defaults")), None)
    content = {
        "study_name": study.study_name,
        "plan": None if plan is None else plan.source,
        "objectives": list(OBJECTIVES),
        "directions": ["minimize"] * len(OBJECTIVES),
        "n_trials": len(trials),
        "n_complete": len(complete),
        "n_failed": sum(t.state == states.FAIL for t in trials),
        "n_infeasible": sum(any(v > 0 for v in t.constraints.values()) for t in complete),
        "defaults": None if defaults is None else _entry(defaults, front_numbers),
        "pareto_front": [_entry(t, front_numbers) for t in front],
    }
    (out / "pareto.json").write_text(json.dumps(content, indent=2) + "\n")
    _plot(study, defaults, out / "pareto.png")
    return content


# -- internals --------------------------------------------------------------------------------


def _entry(trial: optuna.trial.FrozenTrial, front_numbers: set[int]) -> dict:
    entry: dict[str, Any] = {"trial": trial.number, "state": trial.state.name,
                             "on_front": trial.number in front_numbers}
    if trial.values is not None:
        entry.update(zip(OBJECTIVES, trial.values, strict=True))
    entry["params"] = dict(trial.params)
    entry["constraints"] = dict(trial.constraints)
    entry["user_attrs"] = dict(trial.user_attrs)
    return entry


def _plot(study: optuna.Study, defaults: optuna.trial.FrozenTrial | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization.matplotlib import plot_pareto_front

    with _quiet_optuna():
        if not any(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials):
            fig, ax = plt.subplots()
            ax.set_title("no complete trial")
        else:
            ax = plot_pareto_front(study, target_names=["tracking RMS (mm)",
                                                        "executed MSA (m²/s⁴)"])
            fig = ax.figure
            if defaults is not None and defaults.values is not None:
                ax.scatter(*defaults.values, marker="*", s=180, color="black", zorder=5,
                           label="defaults")
                ax.legend()
            ax.set_xscale("log")
            ax.set_yscale("log")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


@contextlib.contextmanager
def _quiet_optuna() -> Iterator[None]:
    """No per-trial log lines (the progress bar says enough), no experimental-API warnings."""
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            yield
    finally:
        optuna.logging.set_verbosity(verbosity)


# -- command line -----------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m scenarios.tune`` parser."""
    p = argparse.ArgumentParser(
        prog="python -m scenarios.tune",
        description="Search controller settings (IK gains, damping, posture weight, "
                    "computed-torque gains, shaping limits) trading tracking error against "
                    "executed MSA; print the Pareto front, write DIR/pareto.json and "
                    "DIR/pareto.png.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--trials", type=int, default=50, help="trials to add to the study")
    p.add_argument("--plan", type=Path, default=DEFAULT_PLAN, metavar="FILE",
                   help="plan file every trial executes (.csv or .npz)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampler and the executor")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help="output folder")
    p.add_argument("--storage", default=None, metavar="URL",
                   help="optuna storage shared by every process of the study (default: "
                        "sqlite:///DIR/study.db)")
    p.add_argument("--study-name", default="controller", help="study name in the storage")
    p.add_argument("--sampler", choices=SAMPLERS, default="tpe",
                   help="multi-objective TPE or NSGA-II")
    p.add_argument("--noise", type=float, default=0.0,
                   help="joint position measurement noise std (rad); it is what high "
                        "feedback gains amplify")
    p.add_argument("--jobs", type=int, default=1, help="trials executed in parallel")
    p.add_argument("--backend", choices=BACKENDS, default="joblib")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the tuning CLI; returns the exit status."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(name)s: %(message)s")
    storage = args.storage or f"sqlite:///{args.out / 'study.db'}"
    try:
        plan = load_plan(args.plan)
        base = tuning_settings(args.seed, measurement_noise_std=args.noise)
        study = tune(plan, args.trials, storage, args.study_name, seed=args.seed,
                     sampler=args.sampler, jobs=args.jobs, backend=args.backend, base=base,
                     progress=not args.no_progress)
    except (ExecutorError, ScenarioInputError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    content = report(study, args.out, plan)
    print(f"study {study.study_name!r} in {redacted(storage)}: {content['n_trials']} trials, "
          f"{content['n_complete']} complete, {content['n_failed']} failed, "
          f"{content['n_infeasible']} infeasible")
    print(f"Pareto front ({len(content['pareto_front'])} trials):")
    print(f"{'trial':>6} {'tracking_rms_mm':>16} {'executed_msa':>13}  params")
    for e in content["pareto_front"]:
        params = ", ".join(f"{k}={v:.3g}" for k, v in e["params"].items())
        print(f"{e['trial']:>6} {e['tracking_rms_mm']:>16.4g} {e['executed_msa']:>13.4g}  "
              f"{params}")
    d = content["defaults"]
    if d is not None and "tracking_rms_mm" in d:
        print(f"defaults (trial {d['trial']}): tracking_rms_mm {d['tracking_rms_mm']:.4g}, "
              f"executed_msa {d['executed_msa']:.4g}, on the front: {d['on_front']}")
    print(f"outputs: {args.out / 'pareto.json'}, {args.out / 'pareto.png'}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
