"""``python -m scenarios quickstart``: the model alone on helical demos (no robot)."""

from __future__ import annotations

import argparse
from pathlib import Path

from scenarios.cli import values
from scenarios.cli.contract import EXIT_OK
from scenarios.experiments.quickstart import quickstart


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``quickstart`` command."""
    p = subparsers.add_parser(
        "quickstart", help="the model alone: a ProMP of helical demos and its writhe",
        description="Model-only quick look, no robot: fit a ProMP to noisy helical "
                    "demonstrations, measure the curvature of its mean (Eqs. 4-7) and its "
                    "writhe around the helix axis (Eqs. 8-10); write OUT/report.json and "
                    "OUT/quickstart.png.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", type=Path, default=Path("runs/quickstart"), help="output folder")
    p.add_argument("--seed", type=values.seed, default=0, help="seed of every random draw")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Print the report, one line per figure."""
    report = quickstart(args.out, args.seed)
    for key, value in report.items():
        print(f"{key:>34}: {value:.4g}" if isinstance(value, float) else f"{key:>34}: {value}")
    print(f"outputs in {args.out}/ (report.json, quickstart.png)")
    return EXIT_OK
