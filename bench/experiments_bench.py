"""Benchmark of the experiments (issue: scenarios); prints ONE JSON object.

1. The planned MSA table: 1000 samples per mode for the 5 default modes of ``feeding``
   (fit included, figures and files excluded). Target <= 5 s. Baseline in the same run: plain
   ``ProMP.sample`` of the same number of trajectories (the bare cost of drawing them).
2. One REPS run, planned (10 updates x 20 samples, ``baseline`` and ``writhe-mean``). Target
   <= 5 s each. Baseline: the same number of ``ProMP.sample`` calls of 20 trajectories.

Medians over repeats (s). These machines are noisy: read the ratios.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.timing import median_time  # noqa: E402
from scenarios.experiments.msa_table import DEFAULT_BETAS, mode_list, msa_table  # noqa: E402
from scenarios.experiments.reps_learning import Task, learn  # noqa: E402
from scenarios.pipeline.fit import fit_scenario_model  # noqa: E402
from scenarios.tasks.registry import get_scenario  # noqa: E402


def main() -> dict:
    n, repeats = 1000, 3
    n_modes = len(mode_list(DEFAULT_BETAS))
    model, _ = fit_scenario_model(get_scenario("feeding"), np.random.default_rng(0))
    rng = np.random.default_rng(1)
    t_table = median_time(lambda: msa_table("feeding", samples=n, seed=0), repeats)
    t_bare = median_time(lambda: [model.promp_.sample(n, rng=rng) for _ in range(n_modes)], repeats)

    pos = model.promp_.mean_trajectory()[0]
    task = Task(model, pos[len(pos) // 2] + 0.03, 0.3)
    reps = {}
    for mode in ("baseline", "writhe-mean"):
        reps[mode] = median_time(lambda m=mode: learn(task, m, 0.5, 10, 20, 0.5,
                                                   np.random.default_rng(2)), repeats)
    t_reps_bare = median_time(lambda: [model.promp_.sample(20, rng=rng) for _ in range(11)],
                              repeats)
    result = {
        "msa_table": {"samples_per_mode": n, "modes": n_modes, "seconds": t_table,
                      "bare_sampling_seconds": t_bare, "ratio_to_bare": t_table / t_bare,
                      "target_seconds": 5.0},
        "reps_run": {"updates": 10, "samples": 20, "seconds": reps,
                     "bare_sampling_seconds": t_reps_bare,
                     "ratio_to_bare": {m: t / t_reps_bare for m, t in reps.items()},
                     "target_seconds": 5.0},
        "targets_met": {"msa_table_le_5s": t_table <= 5.0,
                        "reps_run_le_5s": all(t <= 5.0 for t in reps.values())},
    }
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
