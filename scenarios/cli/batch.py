"""``python -m scenarios batch PLAN_FILE...``: execute plan files in parallel (``run_batch``)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from executor.cli_options import add_plant_options, harden, plant_settings
from executor.settings import ExecutorSettings
from scenarios.batch.backends import ray_cluster
from scenarios.batch.runner import BACKENDS, run_batch
from scenarios.batch.tables import summaries_frame
from scenarios.cli import values
from scenarios.cli.contract import batch_exit_code
from scenarios.scene_io import read_scene


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``batch`` command."""
    defaults = ExecutorSettings()
    p = subparsers.add_parser(
        "batch", help="execute many plan files in parallel",
        description="Execute many plan files on the simulated Panda in parallel; write one run "
                    "folder per plan and DIR/batch.parquet and DIR/batch.csv of the summaries "
                    "(every plan's status, 'crashed' for one whose worker died). DIR is "
                    "written beside it and swapped in when complete; a folder holding other "
                    "files is refused unless --overwrite, and so is one another batch writes.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("plans", nargs="+", type=Path, metavar="PLAN_FILE",
                   help="plan files (.csv with t,x,y,z[,qx,qy,qz,qw] or .npz)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--jobs", type=values.jobs, default=1,
                   help="executions in parallel (-1: all CPUs)")
    p.add_argument("--backend", choices=BACKENDS, default="joblib")
    p.add_argument("--ray-address", default=None, metavar="ADDRESS",
                   help="join this Ray cluster (e.g. 'auto' or 'ray://head:10001') instead of "
                        "starting a local instance")
    p.add_argument("--seed", type=values.seed, default=defaults.seed,
                   help="base seed; plan i gets a seed spawned from it")
    p.add_argument("--solver", default=defaults.solver, help="QP solver (daqp, osqp, proxqp)")
    p.add_argument("--rate", type=values.positive_float, default=defaults.rate_hz,
                   help="control rate (Hz)")
    p.add_argument("--noise", type=values.non_negative_float,
                   default=defaults.measurement_noise_std,
                   help="joint position measurement noise std (rad)")
    p.add_argument("--scene", type=Path, default=None, metavar="JSON",
                   help="JSON list of boxes {half_extents, position, rgba} (m); a scenario's "
                        "scene() boxes are accepted too")
    p.add_argument("--plots", action="store_true", help="write PNG plots into each run folder")
    p.add_argument("--overwrite", action="store_true",
                   help="replace DIR wholesale even if it holds files no run wrote")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_plant_options(p)
    harden(p)
    p.set_defaults(run=run, log_level=logging.ERROR)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the batch; exit status 0 if every plan is ``ok``, else 1 (:func:`batch_exit_code`)."""
    scene = () if args.scene is None else read_scene(args.scene)
    settings = ExecutorSettings(seed=args.seed, solver=args.solver, rate_hz=args.rate,
                                measurement_noise_std=args.noise, scene=scene, plots=args.plots,
                                **plant_settings(args))
    with ray_cluster(args.ray_address if args.backend == "ray" else None):
        summaries = run_batch(args.plans, settings, jobs=args.jobs, backend=args.backend,
                              out_dir=args.out, progress=not args.no_progress,
                              overwrite=args.overwrite)
    parquet, csv = args.out / "batch.parquet", args.out / "batch.csv"
    frame = summaries_frame(summaries)
    shown = [c for c in ("batch_index", "status", "tracking_rms_mm", "executed_msa",
                         "time_scaling", "plan.source") if c in frame.columns]
    print(frame[shown].to_string(index=False))
    print(f"summaries: {parquet} and {csv}")
    return batch_exit_code(s["status"] for s in summaries)
