"""Every scenario end to end: learn, generate a plan for a context, execute it on the Panda."""

import json

import numpy as np
import pytest

from scenarios.errors import ScenarioInputError
from scenarios.pipeline.run import check_context, run_scenario
from scenarios.tasks.registry import get_scenario, scenario_names


@pytest.mark.slow
@pytest.mark.parametrize("name", scenario_names())
def test_default_run_is_ok_and_tracks_within_two_millimetres(name, tmp_path):
    run = run_scenario(name, out=tmp_path, seed=0, plots=False)
    s = run.result.summary
    assert s["status"] == "ok", s.get("message")
    assert s["tracking_rms_mm"] < 2.0
    assert s["n_limit_violations"] == 0
    meta = json.loads((tmp_path / "scenario.json").read_text())
    assert meta["scenario"] == name and meta["mode"] == "writhe-mean"
    if get_scenario(name).context_bounds() is not None:
        low, high = get_scenario(name).context_bounds()
        ctx = np.array(meta["context"])
        assert np.all((low <= ctx) & (ctx <= high))
    assert (tmp_path / "model.npz").exists() and (tmp_path / "log.parquet").exists()


@pytest.mark.slow
def test_same_seed_same_run(tmp_path):
    a = run_scenario("shaking", seed=3, plots=False)
    b = run_scenario("shaking", seed=3, plots=False)
    np.testing.assert_array_equal(a.plan.position, b.plan.position)
    assert a.result.summary["tracking_rms_mm"] == b.result.summary["tracking_rms_mm"]


def test_bad_contexts_are_refused_with_the_reason():
    feeding = get_scenario("feeding")
    with pytest.raises(ScenarioInputError, match="takes 6 context values"):
        check_context(feeding, [0.5, 0.0])
    low, _ = feeding.context_bounds()
    with pytest.raises(ScenarioInputError, match="outside the demonstrated range"):
        check_context(feeding, low - 0.2)
    with pytest.raises(ScenarioInputError, match="takes no context"):
        check_context(get_scenario("shaking", centre_as_context=False), [0.1])
    with pytest.raises(ScenarioInputError, match="takes 3 context values"):
        check_context(get_scenario("shaking"), [0.1])
