"""Controller tuning: a multi-objective optuna search trading tracking error against smoothness.

Each trial executes one plan with controller settings drawn from
:data:`scenarios.tune_space.SEARCH_SPACE` (the differential-IK task gains, damping and posture
weight, the computed-torque gains, the Cartesian shaping limits) and reports two objectives,
both minimized:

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

This module is the command line; the search space is :mod:`scenarios.tune_space`, the study
:mod:`scenarios.tune_study` and the report :mod:`scenarios.tune_report`.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from executor.errors import ExecutorError
from executor.plan import load_plan
from scenarios.batch.runner import BACKENDS
from scenarios.errors import ScenarioInputError
from scenarios.tune_report import report
from scenarios.tune_space import tuning_settings
from scenarios.tune_study import SAMPLERS, redacted, tune

DEFAULT_PLAN = Path(__file__).resolve().parents[1] / "plans" / "circle.csv"
DEFAULT_OUT = Path("runs") / "tune"
EXIT_OK, EXIT_BAD_INPUT = 0, 2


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
