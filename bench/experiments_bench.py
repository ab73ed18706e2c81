"""Benchmark of the experiments; prints ONE JSON object.

1. The planned MSA table of ``feeding``: 1000 samples per row for every default row (the
   no-writhe controls included) on the table's model and on the rest-off model, fits included,
   files excluded. Target <= 5 s. Baseline in the same run: plain ``ProMP.sample`` of as many
   trajectories (the bare cost of drawing them).
2. One planned REPS run (10 updates x 20 samples) per search distribution: ``baseline``,
   ``writhe-mean`` and ``writhe-space`` (both mappings). Target <= 5 s each. Baseline: the same
   number of ``ProMP.sample`` calls of 20 trajectories.
3. Writhe targeting of ``feeding`` (200 contexts x 7 levels x 3 directions, plus perturb).
   Target <= 10 s.

Medians over repeats (s). These machines are noisy: read the ratios.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.timing import median_time  # noqa: E402
from scenarios.experiments.effects import mode_specs  # noqa: E402
from scenarios.experiments.msa_table import DEFAULT_BETAS, msa_table  # noqa: E402
from scenarios.experiments.reps_learning import build_task, learn  # noqa: E402
from scenarios.experiments.targeting import CASES, targeting_case  # noqa: E402
from scenarios.pipeline.fit import fit_scenario_model  # noqa: E402
from scenarios.tasks.registry import get_scenario  # noqa: E402


def main() -> dict:
    n, repeats = 1000, 3
    model, _ = fit_scenario_model(get_scenario("feeding"), np.random.default_rng(0))
    n_rows = len(mode_specs(DEFAULT_BETAS, model.writhe_explained_))
    rng = np.random.default_rng(1)
    t_table = median_time(lambda: msa_table("feeding", samples=n, seed=0, progress=False),
                          repeats)
    # Two models (rest auto and none) sample every row.
    t_bare = median_time(lambda: [model.promp_.sample(n, rng=rng) for _ in range(2 * n_rows)],
                         repeats)

    task = build_task("feeding", seed=0)
    reps = {}
    for mode, mapping in (("baseline", "sample"), ("writhe-mean", "sample"),
                          ("writhe-space", "sample"), ("writhe-space", "mean")):
        reps[f"{mode} ({mapping})" if mode == "writhe-space" else mode] = median_time(
            lambda m=mode, mp=mapping: learn(task, m, 0.5, 10, 20, 0.5,
                                             np.random.default_rng(2), mp), repeats)
    t_reps_bare = median_time(lambda: [model.promp_.sample(20, rng=rng) for _ in range(11)],
                              repeats)
    t_target = median_time(lambda: targeting_case(CASES["feeding"], samples=200), 1)
    result = {
        "msa_table": {"samples_per_row": n, "rows": n_rows, "models": 2, "seconds": t_table,
                      "bare_sampling_seconds": t_bare, "ratio_to_bare": t_table / t_bare,
                      "target_seconds": 5.0},
        "reps_run": {"updates": 10, "samples": 20, "seconds": reps,
                     "bare_sampling_seconds": t_reps_bare,
                     "ratio_to_bare": {m: t / t_reps_bare for m, t in reps.items()},
                     "target_seconds": 5.0},
        "targeting_feeding": {"contexts": 200, "levels": 7, "directions": 3,
                              "seconds": t_target, "target_seconds": 10.0},
        "targets_met": {"msa_table_le_5s": t_table <= 5.0,
                        "reps_run_le_5s": all(t <= 5.0 for t in reps.values()),
                        "targeting_le_10s": t_target <= 10.0},
    }
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
