"""``python -m executor run SCENARIO|DIR``: learn a task, plan for a context, execute the plan.

Registered with the executor's command line through the ``executor.commands`` entry point
(pyproject.toml), so the executor never imports :mod:`scenarios`. The task is a registered
scenario or a folder of one's own demonstrations; the work is
:func:`scenarios.pipeline.run.run_scenario`. ``--help`` lists every scenario's context
components (name, unit, valid range) from the task definitions.
"""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

from executor.cli_options import add_plant_options, plant_settings
from executor.settings import ExecutorSettings
from executor.status import exit_code
from scenarios.cli import values
from scenarios.cli.contract import BAD_INPUT_ERRORS, report_bad_input
from scenarios.demos.files import CONTEXTS_FILE
from scenarios.pipeline.plans import PLAN_MODES
from scenarios.pipeline.run import MODEL_FILE, run_scenario
from scenarios.tasks.folder import demo_folder
from scenarios.tasks.registry import get_scenario, scenario_names


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults after each option (unless None); the epilog's table kept as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default is None or action.default is False:
            return action.help or ""
        return super()._get_help_string(action)


def task(text: str) -> str | Path:
    """A registered scenario name, else a folder of demonstrations (checked when it runs)."""
    if text in scenario_names():
        return text
    path = Path(text)
    if path.exists():
        return path
    raise argparse.ArgumentTypeError(
        f"{text!r} is neither a scenario ({', '.join(scenario_names())}) nor a folder of "
        "demonstrations"
    )


def contexts_help() -> str:
    """The context components of every scenario, as ``--help`` lists them."""
    lines = ["contexts (--context takes the values in this order; each must lie in its range):"]
    for name in scenario_names():
        spec = get_scenario(name).context_spec()
        if spec is None:
            lines.append(f"  {name}: no context")
            continue
        lines.append(f"  {name} ({spec.size} values):")
        lines += spec.describe(indent="    ")
    lines += [f"  DIR: the columns of DIR/{CONTEXTS_FILE} (or the NPZ files' 'context'), in "
              "their order,", "    each within the range the demonstrations cover"]
    return "\n".join(lines)


def add_run_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``python -m executor run``."""
    p = subparsers.add_parser(
        "run", help="learn a scenario or own demonstrations, plan for a context, execute it",
        description=textwrap.fill(
            "Learn a writhe ProMP from a scenario's demonstrations or from a folder of your own "
            "(one CSV t,x,y,z or NPZ file per demonstration, s and m, robot base frame; "
            f"contexts optionally in {CONTEXTS_FILE}), or reuse a saved model; sample a plan "
            "for the context (a random valid one by default), execute it on the simulated "
            f"Panda and write the run folder, with the model as {MODEL_FILE}.", width=79),
        epilog=contexts_help(),
        formatter_class=_HelpFormatter,
    )
    p.add_argument("scenario", type=task, metavar="SCENARIO|DIR",
                   help=f"one of {', '.join(scenario_names())}, or a folder of demonstrations")
    p.add_argument("--context", type=float, nargs="+", default=None, metavar="X",
                   help="context values, in the order and units listed below")
    p.add_argument("--mode", choices=PLAN_MODES, default="writhe-mean",
                   help="sampling mode of the plan")
    p.add_argument("--beta", type=values.unit_interval, default=0.5,
                   help="writhe scale of the tempered mode")
    p.add_argument("--model", type=Path, default=None, metavar="FILE",
                   help=f"reuse a saved model (a run folder's {MODEL_FILE}) instead of learning")
    p.add_argument("--n-basis", type=values.integer_at_least(2), default=None, metavar="N",
                   help="RBFs per dimension of the ProMP (default: the task's own)")
    p.add_argument("--n-chunks", type=values.positive_int, default=None, metavar="N",
                   help="writhe chunks per trajectory, M_sub (default: the task's own)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run folder (default runs/SCENARIO or runs/<folder name>)")
    p.add_argument("--seed", type=values.seed, default=0, metavar="N",
                   help="seed of every random draw")
    p.add_argument("--solver", default="daqp", choices=("daqp", "osqp", "proxqp"),
                   help="QP solver of the differential IK")
    p.add_argument("--gui", action="store_true", help="show PyBullet's GUI, paced to real time")
    add_plant_options(p)
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run folder even if it holds files no run wrote")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the task of ``args``; the exit status."""
    if args.model is not None and (args.n_basis is not None or args.n_chunks is not None):
        return report_bad_input(ValueError(
            "--model reuses a fitted model with its own settings; --n-basis and --n-chunks "
            "apply only when learning one"))
    try:
        scenario = (args.scenario if isinstance(args.scenario, str)
                    else demo_folder(args.scenario))
        name = scenario if isinstance(scenario, str) else scenario.name
        out = args.out or Path("runs") / name
        done = run_scenario(scenario, args.context, args.mode, out, args.seed, args.beta,
                            ExecutorSettings(solver=args.solver, gui=args.gui,
                                             **plant_settings(args)),
                            plots=not args.no_plots,
                            model=args.model,
                            model_settings={"n_basis": args.n_basis, "n_chunks": args.n_chunks},
                            overwrite=args.overwrite)
    except BAD_INPUT_ERRORS as exc:
        # The executor's command line reports its own errors; these come from above it.
        return report_bad_input(exc)
    s = done.result.summary
    print(f"{name}: status {s['status']}" + (f" ({s['message']})" if s.get("message") else ""))
    for key in ("tracking_rms_mm", "tracking_max_mm", "planned_msa", "executed_msa",
                "time_scaling", "n_limit_violations"):
        value = s.get(key)
        print(f"  {key}: {value:.4g}" if isinstance(value, float) else f"  {key}: {value}")
    print(f"outputs in {out}/ (model: {out / MODEL_FILE})")
    return exit_code(s["status"])
