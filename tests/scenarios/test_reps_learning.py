"""REPS learning of a new goal (Eq. (23), Fig. 16): planned and executed rollouts."""

import json

import numpy as np
import pytest

from scenarios.experiments.reps_learning import reps_experiment


def test_reps_improves_the_planned_reward(tmp_path):
    res = reps_experiment("feeding", modes=("baseline", "writhe-mean"), updates=6, samples=20,
                          repetitions=2, seed=0, out=tmp_path, progress=False)
    for row in res["rows"]:
        assert row["last_mean"] > row["first_mean"], row
    saved = json.loads((tmp_path / "reps.json").read_text())
    assert set(saved["curves"]) == {"baseline", "writhe-mean"}
    assert len(saved["curves"]["baseline"]["mean"]) == 7
    assert (tmp_path / "reps_curves.png").stat().st_size > 0


@pytest.mark.slow
def test_reps_scores_executed_rollouts():
    res = reps_experiment("table-touch", modes=("baseline",), updates=1, samples=2,
                          repetitions=1, seed=0, execute=True, progress=False)
    assert res["executed"] is True
    assert np.all(np.isfinite(res["curves"]["baseline"]["mean"]))
