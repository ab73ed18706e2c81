"""``python -m scenarios figures``: fit a model and write its figures (:func:`plot_model`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from model.writhe_promp import WritheProMP
from scenarios.cli import values
from scenarios.cli.contract import EXIT_OK
from scenarios.figures.model_figures import plot_model
from scenarios.pipeline.fit import fit_scenario_model
from scenarios.tasks.registry import get_scenario, scenario_names
from scenarios.tasks.two_curl import two_curl_demos


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``figures`` command."""
    p = subparsers.add_parser(
        "figures", help="fit a model and write its figures",
        description="Fit a writhe ProMP on a scenario's demonstrations (default: a synthetic "
                    "set with two curling axes, with contexts) and write demos.png, "
                    "radius_filtration.png, segments.png, perturbations.png and samples.png; "
                    "print the written paths and the samples' MSA and diversity as JSON.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--scenario", default=None, choices=scenario_names(),
                   help="a registered scenario (default: the two-curl synthetic set)")
    p.add_argument("--out", type=Path, default=Path("runs/figures"), metavar="DIR",
                   help="output folder")
    p.add_argument("--n-demos", type=values.positive_int, default=None, metavar="N",
                   help="demonstrations to fit (default: the scenario's own number; 40 "
                        "two-curl demos)")
    p.add_argument("--seed", type=values.seed, default=0, help="seed of every random draw")
    p.set_defaults(run=run)
    return p


def figures(scenario: str | None, out: Path, n_demos: int | None = None, seed: int = 0) -> dict:
    """Fit on ``scenario`` (None: :func:`two_curl_demos`) and write the figures to ``out``."""
    rng = np.random.default_rng(seed)
    if scenario is None:
        demos, contexts = two_curl_demos(n_demos or 40, rng=rng)
        model = WritheProMP(random_state=seed).fit(demos, contexts)
    else:
        model, demos = fit_scenario_model(get_scenario(scenario), rng, n_demos)
    return plot_model(model, demos, out, seed=seed)


def run(args: argparse.Namespace) -> int:
    print(json.dumps(figures(args.scenario, args.out, args.n_demos, args.seed), indent=2))
    return EXIT_OK
