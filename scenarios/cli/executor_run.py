"""``python -m executor run SCENARIO``: learn a scenario, plan for a context, execute the plan.

Registered with the executor's command line through the ``executor.commands`` entry point
(pyproject.toml), so the executor never imports :mod:`scenarios`. The work is
:func:`scenarios.pipeline.run.run_scenario`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from executor.settings import ExecutorSettings
from model import ModelError
from scenarios.cli import values
from scenarios.cli.contract import EXIT_FAULT, EXIT_OK, report_bad_input
from scenarios.errors import ScenarioError
from scenarios.pipeline.plans import PLAN_MODES
from scenarios.pipeline.run import run_scenario
from scenarios.tasks.registry import scenario_names


def add_run_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``python -m executor run``."""
    p = subparsers.add_parser(
        "run", help="learn a scenario, generate a plan for a context, execute it",
        description="Learn the scenario's writhe ProMP from its demonstrations, sample a plan "
                    "for the context (a random valid one by default), execute it on the "
                    "simulated Panda and write the run folder.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("scenario", choices=scenario_names(), metavar="SCENARIO",
                   help=f"one of {', '.join(scenario_names())}")
    p.add_argument("--context", type=float, nargs="+", default=None, metavar="X",
                   help="context values (m), e.g. plate x y z then mouth x y z for feeding")
    p.add_argument("--mode", choices=PLAN_MODES, default="writhe-mean",
                   help="sampling mode of the plan")
    p.add_argument("--beta", type=float, default=0.5, help="writhe scale of the tempered mode")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run folder (default runs/SCENARIO)")
    p.add_argument("--seed", type=values.seed, default=0, metavar="N",
                   help="seed of every random draw")
    p.add_argument("--solver", default="daqp", choices=("daqp", "osqp", "proxqp"),
                   help="QP solver of the differential IK")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the scenario of ``args``; the exit status."""
    out = args.out or Path("runs") / args.scenario
    try:
        done = run_scenario(args.scenario, args.context, args.mode, out, args.seed, args.beta,
                            ExecutorSettings(solver=args.solver), plots=not args.no_plots)
    except (ScenarioError, ModelError) as exc:
        # The executor's command line reports its own errors; these come from above it.
        return report_bad_input(exc)
    s = done.result.summary
    print(f"{args.scenario}: status {s['status']}" + (f" ({s['message']})" if s.get("message")
                                                       else ""))
    for key in ("tracking_rms_mm", "tracking_max_mm", "planned_msa", "executed_msa",
                "time_scaling", "n_limit_violations"):
        value = s.get(key)
        print(f"  {key}: {value:.4g}" if isinstance(value, float) else f"  {key}: {value}")
    print(f"outputs in {out}/")
    return EXIT_OK if done.result.ok else EXIT_FAULT
