"""``python -m scenarios reps``: REPS on a new goal (``experiments.reps_learning``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from executor.cli_options import add_plant_options, harden, plant_settings
from executor.settings import ExecutorSettings
from scenarios.batch.runner import BACKENDS
from scenarios.cli import values
from scenarios.cli.contract import EXIT_OK
from scenarios.experiments.reps_learning import REPS_MODES, reps_experiment, to_markdown
from scenarios.experiments.reps_merge import merge_files
from scenarios.tasks.registry import scenario_names


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``reps`` command."""
    p = subparsers.add_parser(
        "reps", help="REPS learning of a new goal (Eq. 23, Fig. 16): weight space, writhe "
                     "modulation, writhe space and their no-writhe controls",
        description="REPS learning of a new goal (Eq. (23), Fig. 16): learning curves over "
                    "repetitions of every search distribution: in weight space (baseline, "
                    "mean, shrunk(beta), writhe, writhe-mean, tempered(beta)) and through the "
                    "model learned with context (writhe-space over [w; s], and its no-writhe "
                    "controls context-space over s and pca-space over as many principal "
                    "coordinates as the writhe has). --execute scores what the simulated "
                    "Panda executed, every update's rollouts through the batch runner. Writes "
                    "OUT/reps.json, reps.md and reps_curves.png.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--scenario", default="feeding", choices=scenario_names())
    p.add_argument("--modes", nargs="+", default=None, choices=REPS_MODES,
                   help="search distributions (default: all the task supports)")
    p.add_argument("--beta", type=values.unit_interval, default=0.5,
                   help="covariance scale of shrunk and tempered")
    p.add_argument("--mapping", default="sample", choices=("sample", "mean"),
                   help="writhe-space and its controls: weights drawn from p(omega | z, s) or "
                        "its mean")
    p.add_argument("--updates", type=values.non_negative_int, default=10)
    p.add_argument("--samples", type=values.sample_size, default=20, help="rollouts per update")
    p.add_argument("--repetitions", type=values.positive_int, default=10)
    p.add_argument("--epsilon", type=values.positive_float, default=0.5, help="KL bound (nats)")
    p.add_argument("--msa-weight", type=values.non_negative_float, default=None,
                   help="lambda of Eq. (23); default: calibrated on the initial samples")
    p.add_argument("--seed", type=values.seed, default=0)
    p.add_argument("--execute", action="store_true",
                   help="score executed trajectories (one simulation per rollout)")
    p.add_argument("--jobs", type=values.jobs, default=1, help="parallel executions")
    p.add_argument("--backend", default="joblib", choices=BACKENDS)
    p.add_argument("--out", type=Path, default=Path("runs/reps"))
    p.add_argument("--merge", type=Path, nargs="+", default=None, metavar="REPS_JSON",
                   help="learn nothing: join the reps.json of earlier runs of one setup with "
                        "different learners into one table and figure in OUT (each learner "
                        "draws from its own streams, so its rows are those of a joint run)")
    add_plant_options(p)
    harden(p)
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Learn every mode's curves (or merge earlier runs); print the table and the outputs."""
    if args.merge is not None:
        print(to_markdown(merge_files(args.merge, args.out)))
        print(f"outputs in {args.out}/ (reps.json, reps.md, reps_curves.png)")
        return EXIT_OK
    res = reps_experiment(args.scenario, args.modes, args.beta, args.updates, args.samples,
                          args.repetitions, args.epsilon, args.msa_weight, args.seed,
                          args.execute, args.out, jobs=args.jobs, backend=args.backend,
                          mapping=args.mapping,
                          executor=ExecutorSettings(**plant_settings(args)))
    print(to_markdown(res))
    print(f"outputs in {args.out}/ (reps.json, reps.md, reps_curves.png)")
    return EXIT_OK
