"""``python -m scenarios targeting``: writhe targeting (``experiments.targeting``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from scenarios.cli import values
from scenarios.cli.contract import EXIT_OK
from scenarios.experiments.outputs import json_ready
from scenarios.experiments.targeting import CASES, DEFAULT_LEVELS, targeting, to_markdown


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``targeting`` command."""
    cases = ", ".join(f"{c.label} ({c.note})" if c.note else c.label for c in CASES.values())
    p = subparsers.add_parser(
        "targeting", help="ask the model for a writhe and measure the writhe of what comes out",
        description="Writhe targeting, what only a writhe model can do: condition on writhe "
                    "values inside and beyond the demonstrations' spread (levels in standard "
                    "deviations of p(w | s) along the leading writhe directions), recompute the "
                    "writhe of the conditioned samples and of the perturb trajectories, and "
                    "report slope and R² of achieved against asked, MSA and diversity. Cases: "
                    f"{cases}. Writes OUT/targeting.json, targeting.md and targeting.png.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--scenario", nargs="+", default=["all"], choices=[*CASES, "all"],
                   help="cases to measure")
    p.add_argument("--samples", type=values.sample_size, default=200,
                   help="random contexts (conditioned samples) per level and direction")
    p.add_argument("--levels", type=values.finite_float, nargs="+",
                   default=list(DEFAULT_LEVELS), help="asked offsets (σ of p(w | s))")
    p.add_argument("--directions", type=values.positive_int, default=3,
                   help="leading writhe directions to move")
    p.add_argument("--perturb-contexts", type=values.positive_int, default=20,
                   help="contexts of the perturb trajectories")
    p.add_argument("--seeds", type=values.seed, nargs="+", default=[0],
                   help="seeds of the demo sets, fits and draws: the tables and figure are the "
                        "first's, the others give the spread over demo sets")
    p.add_argument("--calibrate", action="store_true",
                   help="measure every case also with calibrated conditioning (condition on the "
                        "value whose conditional mean trajectory has the asked writhe, found by "
                        "Newton steps; tens of times slower), side by side with the raw one")
    p.add_argument("--jobs", type=values.jobs, default=1,
                   help="processes measuring cases and seeds in parallel (same numbers)")
    p.add_argument("--out", type=Path, default=Path("runs/targeting"))
    p.add_argument("--json", action="store_true", help="print the JSON instead of Markdown")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Measure every case; print the tables (or JSON) and where the outputs are."""
    cases = list(CASES) if "all" in args.scenario else list(dict.fromkeys(args.scenario))
    res = targeting(cases, args.samples, args.levels, args.directions, args.perturb_contexts,
                    args.seeds, args.out, args.calibrate, args.jobs)
    if args.json:
        print(json.dumps(json_ready(res), indent=1))
    else:
        print(to_markdown(res))
        print(f"outputs in {args.out}/ (targeting.json, targeting.md, targeting.png)")
    return EXIT_OK
