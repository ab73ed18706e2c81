"""``python -m scenarios demos``: write a scenario's demonstrations as files of one's own.

The folder is in the layout :func:`scenarios.load_demos` reads (:mod:`scenarios.demos.files`),
so it is both an example of that layout and a starting point: edit or replace the files, then
``python -m executor run DIR``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from scenarios.cli import values
from scenarios.cli.contract import EXIT_OK
from scenarios.demos.files import save_demos
from scenarios.tasks.registry import get_scenario, scenario_names


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``demos`` command."""
    p = subparsers.add_parser(
        "demos", help="write a scenario's demonstrations as a folder of CSV or NPZ files",
        description="Write a scenario's demonstrations (and contexts.csv for CSV sets with "
                    "context) into an empty folder, one file per demonstration, in the layout "
                    "'python -m executor run DIR' learns from.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--scenario", required=True, choices=scenario_names(),
                   help="the scenario whose demonstrations to write")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="folder to write (created; it must hold no demonstrations yet)")
    p.add_argument("--n-demos", type=values.positive_int, default=None, metavar="N",
                   help="number of demonstrations (default: the scenario's own)")
    p.add_argument("--format", choices=("csv", "npz"), default="csv", help="file format")
    p.add_argument("--seed", type=values.seed, default=0, help="seed of the demonstrations")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Write the folder and say how to learn from it."""
    demos = get_scenario(args.scenario).demos(args.n_demos, np.random.default_rng(args.seed))
    paths = save_demos(demos, args.out, fmt=args.format)
    print(f"{demos.n_demos} demonstrations of {args.scenario} in {args.out}/ "
          f"({len(paths)} files); learn and execute: python -m executor run {args.out}")
    return EXIT_OK
