"""``python -m scenarios msa-table``: the MSA table of Sect. 4 (``experiments.msa_table``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from executor.cli_options import add_plant_options, harden, plant_settings
from executor.settings import ExecutorSettings
from scenarios.batch.runner import BACKENDS
from scenarios.cli import values
from scenarios.cli.contract import EXIT_OK
from scenarios.experiments.msa_table import DEFAULT_BETAS, REST_CHOICES, msa_table, to_markdown
from scenarios.experiments.outputs import json_ready
from scenarios.tasks.registry import scenario_names


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``msa-table`` command."""
    p = subparsers.add_parser(
        "msa-table", help="the MSA table of Sect. 4, every sampling mode and its no-writhe "
                          "controls, planned and executed",
        description="The MSA table of Sect. 4 for every sampling mode (baseline, mean, "
                    "shrunk(beta), writhe, writhe-mean, tempered(beta)) and the writhe modes' "
                    "equal-variance no-writhe controls, planned and executed: one trajectory per "
                    "mode for each of --samples random valid contexts; the planned MSA with the "
                    "rest constraint off over on; the writhe's own effect (each writhe mode "
                    "against its no-writhe controls); with --execute K, K plans per mode "
                    "executed on the simulated Panda. Writes OUT/NAME/msa_table.json, "
                    "msa_table.md and msa_hist.png.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--scenario", default="feeding", choices=[*scenario_names(), "all"],
                   help="scenario, or all of them")
    p.add_argument("--samples", type=values.sample_size, default=1000, help="samples per mode")
    p.add_argument("--execute", type=values.non_negative_int, default=0, metavar="K",
                   help="execute K plans per mode on the simulated Panda")
    p.add_argument("--betas", type=values.unit_interval, nargs="*", default=list(DEFAULT_BETAS),
                   help="covariance scales of the shrunk and tempered rows")
    p.add_argument("--rest", default="auto", choices=REST_CHOICES,
                   help="the model's rest constraint for the table (the rest off / on column "
                        "is computed either way)")
    p.add_argument("--seed", type=values.seed, default=0, help="seed of every random draw")
    p.add_argument("--jobs", type=values.jobs, default=1, help="parallel executions")
    p.add_argument("--backend", default="joblib", choices=BACKENDS)
    p.add_argument("--out", type=Path, default=Path("runs/msa_table"),
                   help="output root; one folder per scenario")
    p.add_argument("--json", action="store_true", help="print the JSON instead of Markdown")
    add_plant_options(p)
    harden(p)
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Build the table of every scenario asked for; print Markdown (or JSON with --json)."""
    names = scenario_names() if args.scenario == "all" else [args.scenario]
    results = []
    for name in names:
        res = msa_table(name, args.samples, args.execute, args.seed, args.betas,
                        args.out / name, args.jobs, args.backend, args.rest,
                        executor=ExecutorSettings(**plant_settings(args)))
        results.append(res)
        if not args.json:
            print(to_markdown(res))
    if args.json:
        print(json.dumps(json_ready(results if len(results) > 1 else results[0]), indent=1))
    return EXIT_OK
