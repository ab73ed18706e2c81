"""Closed loop on the realistic plant (``plant="panda"``) against the ideal one.

The plausible band of tracking RMS on the panda plant, 0.02-2 mm, is documented in
docs/design.md ("Executor: the realistic plant"): a real Panda tracks to tenths of a millimetre
at best, and below 0.02 mm the plant would be as good as the model.
"""

from __future__ import annotations

import numpy as np
import pytest

from executor import execute
from executor.plan import load_plan
from executor.plant_panda import TAU_RATE_MAX
from executor.settings import ExecutorSettings
from tests.executor_helpers import TABLE_TOUCH, short_plan

PLAUSIBLE_RMS_MM = (0.02, 2.0)


def _run(plan, robot, **kw):
    return execute(plan, ExecutorSettings(settle_s=0.1, plots=False, **kw), robot=robot)


@pytest.fixture(scope="module")
def circle_runs(robot):
    plan = short_plan()
    return {p: _run(plan, robot, plant=p) for p in ("ideal", "panda")}


def _check_realistic(result, ideal_rms_mm):
    s, log = result.summary, result.log
    assert s["status"] == "ok", s.get("message")
    assert s["plant"]["name"] == "panda" and s["settings"]["plant"] == "panda"
    assert ideal_rms_mm < s["tracking_rms_mm"]
    assert PLAUSIBLE_RMS_MM[0] <= s["tracking_rms_mm"] <= PLAUSIBLE_RMS_MM[1]
    assert s["n_limit_violations"] == 0, s["limit_violations"]
    tau = np.asarray(log["tau"])
    rate = np.abs(np.diff(tau, axis=0)) / (1.0 / s["settings"]["rate_hz"])
    assert rate.max() <= TAU_RATE_MAX * (1 + 1e-9)


def test_the_ideal_plant_still_tracks_as_before(circle_runs):
    s = circle_runs["ideal"].summary
    assert s["plant"]["name"] == "ideal" and s["tracking_rms_mm"] < 0.05


def test_the_circle_on_the_panda_plant(circle_runs):
    _check_realistic(circle_runs["panda"], circle_runs["ideal"].summary["tracking_rms_mm"])


def test_a_scenario_plan_on_the_panda_plant(robot):
    plan = load_plan(TABLE_TOUCH)
    ideal = _run(plan, robot, plant="ideal").summary["tracking_rms_mm"]
    _check_realistic(_run(plan, robot, plant="panda"), ideal)


def test_a_known_payload_tracks_better_than_an_unknown_one(robot):
    plan = short_plan()
    rms = {known: _run(plan, robot, plant="panda", payload_mass_kg=0.3,
                       payload_com_m=(0.0, 0.0, 0.15), payload_known=known).summary
           for known in (False, True)}
    assert all(s["status"] == "ok" for s in rms.values())
    assert rms[True]["tracking_rms_mm"] < rms[False]["tracking_rms_mm"]
    assert rms[True]["plant"]["payload_known"] is True
