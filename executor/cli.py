"""Command line: ``python -m executor track PLAN --out DIR [options]``, and the exit statuses.

Subcommands are argparse subparsers; each registers itself with an ``add_*_parser(subparsers)``
function and sets ``func``. More (``run``, a whole scenario) are added beside ``track`` by
passing their registration functions as ``extra_commands`` to :func:`build_parser` or
:func:`main`, so that packages above the executor extend the command line without the executor
importing them.

One exit-status contract for every subcommand, enforced here (:func:`main`):
0 ok; 1 the arm stopped on a fault, was interrupted or deviated from the plan; 2 bad input
(nothing was run, a one-line message, no traceback); 3 an internal error (with its traceback).
A subcommand's ``func(args)`` returns an exit status or any result with a ``status`` (mapped by
:func:`executor.status.exit_code`); bad option values are argparse errors
(:mod:`executor.cli_options` checks the common ones in every subcommand); an
:class:`~executor.errors.ExecutorError` that is a ``ValueError``, or an error class a subcommand
lists in ``set_defaults(input_errors=...)``, is bad input.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

from executor.cli_options import (
    add_plant_options,
    add_reference_options,
    harden,
    plant_settings,
    reference_settings,
)
from executor.compare import add_compare_parser
from executor.errors import ExecutorError, SettingsError
from executor.execution import execute
from executor.plan import load_plan
from executor.settings import RATE_RANGE_HZ, ExecutorSettings
from executor.status import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL_ERROR,
    EXIT_OK,
    EXIT_STATUS_HELP,
    EXIT_STOPPED,
    exit_code,
)
from executor.view import add_view_parser

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAULT", "EXIT_INTERNAL_ERROR", "EXIT_OK", "add_track_parser",
           "build_parser", "main", "run_track"]
#: Kept for callers of the first version (1: the arm stopped).
EXIT_FAULT = EXIT_STOPPED


def build_parser(extra_commands: Sequence[Callable] = ()) -> argparse.ArgumentParser:
    """The ``python -m executor`` parser: ``track`` and any ``extra_commands``.

    Parameters
    ----------
    extra_commands : sequence of callable
        ``register(subparsers) -> argparse.ArgumentParser`` functions, each adding one
        subcommand that sets ``func(args) -> int | result``.
    """
    parser = argparse.ArgumentParser(
        prog="python -m executor",
        description="Execute Cartesian plans on a simulated Franka Panda (PyBullet) through "
                    "ruckig shaping and a differential-IK QP, and log how it went.",
        epilog=EXIT_STATUS_HELP,
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_track_parser(subparsers)
    add_compare_parser(subparsers)
    add_view_parser(subparsers)
    for register in extra_commands:
        register(subparsers)
    for sub in subparsers.choices.values():
        harden(sub)
        if not sub.epilog:
            sub.epilog = EXIT_STATUS_HELP
    return parser


def add_track_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``track`` subcommand."""
    defaults = ExecutorSettings()
    p = subparsers.add_parser(
        "track", help="execute one plan file and write a run folder",
        description="Execute one plan (CSV with header t,x,y,z[,qx,qy,qz,qw] in s and m, or NPZ "
                    "with t, position[, orientation]) and write DIR/log.parquet, "
                    "DIR/summary.json, DIR/plan.csv and PNG plots. The folder is written "
                    "beside it (DIR.incomplete) and swapped in when complete.",
        epilog=EXIT_STATUS_HELP,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("plan", type=Path, metavar="PLAN", help="plan file (.csv or .npz)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="run folder to write (an earlier run there is replaced wholesale)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace DIR even if it holds files no run wrote")
    p.add_argument("--solver", default=defaults.solver, choices=("daqp", "osqp", "proxqp"),
                   help="QP solver of the differential IK")
    p.add_argument("--rate", type=float, default=defaults.rate_hz, metavar="HZ",
                   help=f"control and simulation rate (Hz), in [{RATE_RANGE_HZ[0]:g}, "
                        f"{RATE_RANGE_HZ[1]:g}]")
    p.add_argument("--seed", type=int, default=defaults.seed, metavar="N",
                   help="seed of every random draw (only measurement noise draws), >= 0")
    p.add_argument("--gui", action="store_true", help="show PyBullet's GUI, paced to real time")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--settle", type=float, default=defaults.settle_s, metavar="S",
                   help="time held at the first point before tracking (s), in [0, 60]")
    p.add_argument("--max-tracking-error", type=float, default=defaults.max_tracking_error_m,
                   metavar="M", help="TCP error from the shaped reference that stops the arm (m)")
    p.add_argument("--max-deviation", type=float, default=defaults.max_deviation_m,
                   metavar="M", help="largest TCP distance from the plan for status ok (m)")
    p.add_argument("--max-duration", type=float, default=defaults.max_plan_duration_s,
                   metavar="S", help="longest plan accepted (s)")
    p.add_argument("--no-time-scaling", action="store_true",
                   help="never slow the plan down (infeasible parts are shaped instead)")
    p.add_argument("--cartesian-scaling-only", action="store_true",
                   help="time-scale against the Cartesian limits only (skip the joint IK check)")
    p.add_argument("--noise", type=float, default=defaults.measurement_noise_std, metavar="RAD",
                   help="joint encoder noise std (rad), in [0, 0.01]; 0 = ideal sensing")
    p.add_argument("--scene", type=Path, metavar="JSON",
                   help='JSON list of boxes {"half_extents": [..], "position": [..], '
                        '"rgba": [..], "collision": true|false} (m)')
    add_plant_options(p)
    add_reference_options(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run_track)
    return p


def run_track(args: argparse.Namespace) -> int:
    """Execute ``args.plan`` and write ``args.out``; return the exit status."""
    scene = ()
    if args.scene is not None:
        try:
            scene = tuple(json.loads(args.scene.read_text()))
        except (OSError, ValueError, TypeError) as exc:
            raise SettingsError(f"{args.scene}: not a JSON list of boxes ({exc})") from exc
    settings = ExecutorSettings(
        rate_hz=args.rate, solver=args.solver, seed=args.seed, gui=args.gui,
        settle_s=args.settle, max_tracking_error_m=args.max_tracking_error,
        max_deviation_m=args.max_deviation, max_plan_duration_s=args.max_duration,
        time_scaling=not args.no_time_scaling,
        joint_time_scaling=not args.cartesian_scaling_only,
        measurement_noise_std=args.noise, scene=scene, plots=not args.no_plots,
        **plant_settings(args), **reference_settings(args),
    )
    result = execute(load_plan(args.plan), settings, out_dir=args.out,
                     overwrite=args.overwrite)
    s = result.summary
    if not args.quiet:
        print(f"status: {s['status']}" + (f" ({s['message']})" if s.get("message") else ""))
        for key in ("time_scaling", "tracking_rms_mm", "tracking_max_mm", "planned_msa",
                    "executed_msa", "joint_acc_peak_ratio", "torque_peak_ratio",
                    "stop_joint_acc_peak_ratio", "n_limit_violations", "real_time_factor"):
            value = s.get(key)
            print(f"  {key}: {value:.4g}" if isinstance(value, float) else f"  {key}: {value}")
        print(f"run folder: {args.out}")
    return exit_code(s["status"])


def main(argv: Sequence[str] | None = None, extra_commands: Sequence[Callable] = ()) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the subcommand, return the exit status.

    ``extra_commands`` as in :func:`build_parser`. See the module docstring for the contract.
    """
    args = build_parser(extra_commands).parse_args(argv)  # bad options: SystemExit(2)
    logging.basicConfig(level=logging.ERROR if getattr(args, "quiet", False) else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    bad_input = (ValueError, *getattr(args, "input_errors", ()))
    try:
        outcome = args.func(args)
    except ExecutorError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT if isinstance(exc, bad_input) else EXIT_INTERNAL_ERROR
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_STOPPED
    except Exception as exc:
        if getattr(args, "input_errors", ()) and isinstance(exc, args.input_errors):
            print(f"error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        traceback.print_exc()
        return EXIT_INTERNAL_ERROR
    if isinstance(outcome, int) and not isinstance(outcome, bool):
        return outcome
    status = getattr(outcome, "status", None)
    return EXIT_OK if status is None and outcome is None else exit_code(str(status))
