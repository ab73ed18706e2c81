"""``python -m scenarios tune``: search controller settings (``experiments.tuning``)."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from executor.cli_options import add_plant_options, harden, plant_settings
from executor.plan import load_plan
from scenarios.batch.runner import BACKENDS
from scenarios.cli import values
from scenarios.cli.contract import EXIT_OK, EXIT_STOPPED
from scenarios.experiments.tuning.report import report
from scenarios.experiments.tuning.space import tuning_settings
from scenarios.experiments.tuning.study import LAST_SESSION_INTERRUPTED, SAMPLERS, redacted, tune

# The example plan shipped beside the packages (a source checkout or an editable install).
DEFAULT_PLAN = Path(__file__).resolve().parents[2] / "plans" / "circle.csv"
DEFAULT_OUT = Path("runs") / "tune"


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``tune`` command."""
    p = subparsers.add_parser(
        "tune", help="search controller settings: tracking error vs executed MSA",
        description="Search controller settings (IK gains, damping, posture weight, "
                    "computed-torque gains, shaping limits) trading tracking error against "
                    "executed MSA; print the Pareto front, write DIR/pareto.json and "
                    "DIR/pareto.png.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--trials", type=values.positive_int, default=50,
                   help="trials to add to the study")
    p.add_argument("--plan", type=Path, default=DEFAULT_PLAN, metavar="FILE",
                   help="plan file every trial executes (.csv or .npz)")
    p.add_argument("--seed", type=values.seed, default=0,
                   help="seed of the sampler and the executor")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help="output folder")
    p.add_argument("--storage", default=None, metavar="URL",
                   help="optuna storage shared by every process of the study (default: "
                        "sqlite:///DIR/study.db)")
    p.add_argument("--study-name", default="controller", help="study name in the storage")
    p.add_argument("--sampler", choices=SAMPLERS, default="tpe",
                   help="multi-objective TPE or NSGA-II")
    p.add_argument("--noise", type=values.non_negative_float, default=0.0,
                   help="joint position measurement noise std (rad); it is what high "
                        "feedback gains amplify")
    p.add_argument("--jobs", type=values.jobs, default=1, help="trials executed in parallel")
    p.add_argument("--backend", choices=BACKENDS, default="joblib")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_plant_options(p)
    harden(p)
    p.set_defaults(run=run, log_level=logging.ERROR)
    return p


def run(args: argparse.Namespace) -> int:
    """Add the trials, write the report, print the front; exit status 1 after SIGINT (the
    report of the trials so far is written all the same)."""
    storage = args.storage or f"sqlite:///{args.out / 'study.db'}"
    plan = load_plan(args.plan)
    base = tuning_settings(args.seed, measurement_noise_std=args.noise, **plant_settings(args))
    study = tune(plan, args.trials, storage, args.study_name, seed=args.seed,
                 sampler=args.sampler, jobs=args.jobs, backend=args.backend, base=base,
                 progress=not args.no_progress)
    content = report(study, args.out, plan)
    print(f"study {study.study_name!r} in {redacted(storage)}: {content['n_trials']} trials, "
          f"{content['n_complete']} complete, {content['n_failed']} failed, "
          f"{content['n_infeasible']} infeasible, {content['n_pruned']} pruned (tracking the "
          f"plan worse than {content['max_tracking_rms_mm']:g} mm RMS or deviated)")
    if content["interrupted_trials"]:
        print(f"interrupted trials (failed): {content['interrupted_trials']}")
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
    if study.user_attrs.get(LAST_SESSION_INTERRUPTED):
        print("interrupted", file=sys.stderr)
        return EXIT_STOPPED
    return EXIT_OK
