"""Command line: ``python -m executor track PLAN --out DIR [options]``.

Subcommands are argparse subparsers; each registers itself with an ``add_*_parser(subparsers)``
function and sets ``func``. More (a ``run`` of a whole scenario, say) are added beside ``track``
by passing their registration functions as ``extra_commands`` to :func:`build_parser` or
:func:`main`, so that packages above the executor can extend the command line without the
executor importing them.

Exit status: 0 if the plan was executed to its end, 1 if a fault stopped the arm (the run folder
is still complete and says which), 2 on bad input (plan file, settings).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from executor.errors import ExecutorError
from executor.loop import execute
from executor.plan import load_plan
from executor.settings import ExecutorSettings

EXIT_OK, EXIT_FAULT, EXIT_BAD_INPUT = 0, 1, 2


def build_parser(extra_commands: Sequence[Callable] = ()) -> argparse.ArgumentParser:
    """The ``python -m executor`` parser: ``track`` and any ``extra_commands``.

    Parameters
    ----------
    extra_commands : sequence of callable
        ``register(subparsers) -> argparse.ArgumentParser`` functions, each adding one
        subcommand that sets ``func(args) -> int``.
    """
    parser = argparse.ArgumentParser(
        prog="python -m executor",
        description="Execute Cartesian plans on a simulated Franka Panda (PyBullet) through "
                    "ruckig shaping and a differential-IK QP, and log how it went.",
        epilog="Exit status: 0 ok, 1 stopped on a fault (see summary.json), 2 bad input.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_track_parser(subparsers)
    for register in extra_commands:
        register(subparsers)
    return parser


def add_track_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``track`` subcommand."""
    defaults = ExecutorSettings()
    p = subparsers.add_parser(
        "track", help="execute one plan file and write a run folder",
        description="Execute one plan (CSV with header t,x,y,z[,qx,qy,qz,qw] in s and m, or NPZ "
                    "with t, position[, orientation]) and write DIR/log.parquet, "
                    "DIR/summary.json, DIR/plan.csv and PNG plots.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("plan", type=Path, metavar="PLAN", help="plan file (.csv or .npz)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="run folder to create (existing run files are replaced)")
    p.add_argument("--solver", default=defaults.solver, choices=("daqp", "osqp", "proxqp"),
                   help="QP solver of the differential IK")
    p.add_argument("--rate", type=float, default=defaults.rate_hz, metavar="HZ",
                   help="control and simulation rate (Hz)")
    p.add_argument("--seed", type=int, default=defaults.seed, metavar="N",
                   help="seed of every random draw (only measurement noise draws)")
    p.add_argument("--gui", action="store_true", help="show PyBullet's GUI, paced to real time")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--settle", type=float, default=defaults.settle_s, metavar="S",
                   help="time held at the first point before tracking (s)")
    p.add_argument("--max-tracking-error", type=float, default=defaults.max_tracking_error_m,
                   metavar="M", help="TCP error from the shaped reference that stops the arm (m)")
    p.add_argument("--no-time-scaling", action="store_true",
                   help="never slow the plan down (infeasible parts are shaped instead)")
    p.add_argument("--cartesian-scaling-only", action="store_true",
                   help="time-scale against the Cartesian limits only (skip the joint IK check)")
    p.add_argument("--noise", type=float, default=defaults.measurement_noise_std, metavar="RAD",
                   help="joint position measurement noise std (rad), 0 = off")
    p.add_argument("--scene", type=Path, metavar="JSON",
                   help='JSON list of boxes {"half_extents": [..], "position": [..], '
                        '"rgba": [..]} (m)')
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
            raise ExecutorError(f"{args.scene}: not a JSON list of boxes ({exc})") from exc
    settings = ExecutorSettings(
        rate_hz=args.rate, solver=args.solver, seed=args.seed, gui=args.gui,
        settle_s=args.settle, max_tracking_error_m=args.max_tracking_error,
        time_scaling=not args.no_time_scaling,
        joint_time_scaling=not args.cartesian_scaling_only,
        measurement_noise_std=args.noise, scene=scene, plots=not args.no_plots,
    )
    result = execute(load_plan(args.plan), settings, out_dir=args.out)
    s = result.summary
    if not args.quiet:
        print(f"status: {s['status']}" + (f" ({s['message']})" if s.get("message") else ""))
        for key in ("time_scaling", "tracking_rms_mm", "tracking_max_mm", "planned_msa",
                    "executed_msa", "joint_acc_peak_ratio", "torque_peak_ratio",
                    "n_limit_violations", "real_time_factor"):
            value = s.get(key)
            print(f"  {key}: {value:.4g}" if isinstance(value, float) else f"  {key}: {value}")
        print(f"run folder: {args.out}")
    return EXIT_OK if result.ok else EXIT_FAULT


def main(argv: Sequence[str] | None = None, extra_commands: Sequence[Callable] = ()) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the subcommand, return the exit status.

    ``extra_commands`` as in :func:`build_parser`.
    """
    args = build_parser(extra_commands).parse_args(argv)
    logging.basicConfig(level=logging.ERROR if getattr(args, "quiet", False) else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except ExecutorError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
