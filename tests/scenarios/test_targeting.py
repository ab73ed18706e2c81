"""Writhe targeting: the statistics on closed-form cases, the criterion on every case the model
can target (raw and with calibrated conditioning), and a control that shows the measurement can
fail.

Targetable (docs/design.md, "Writhe targeting"): feeding, table-touch, handwriting and shaking
(whose context is its centre). Shaking without context is not: its centre varies by +-2 cm
between demonstrations, unexplained, so the demonstrations pass within millimetres of any axis
through its loops and their writhe jumps with the side they pass on.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from model import WritheProMP
from scenarios.errors import ScenarioInputError
from scenarios.experiments.outputs import json_ready
from scenarios.experiments.targeting import (
    CASES,
    MIN_R2,
    SLOPE_RANGE,
    fit_line,
    targeting,
    targeting_case,
    targeting_stats,
)
from scenarios.tasks.registry import get_scenario

TARGETABLE = ("feeding", "table-touch", "handwriting", "shaking")


def test_fit_line_against_scipy():
    rng = np.random.default_rng(0)
    x = rng.normal(size=50)
    y = 0.8 * x + 0.3 + 0.2 * rng.normal(size=50)
    slope, r2 = fit_line(x, y)
    ref = stats.linregress(x, y)
    assert slope == pytest.approx(ref.slope) and r2 == pytest.approx(ref.rvalue**2)


def test_targeting_stats_on_a_closed_form_response():
    levels = np.array([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0])
    # Direction 0 realizes 90 % of the ask, direction 1 all of it plus a bias of 0.2; each level
    # has two samples at +-0.1 around its mean.
    means = np.stack([0.9 * levels, levels + 0.2])
    achieved = means[..., None] + np.array([-0.1, 0.1])
    st = targeting_stats(levels, achieved)
    assert st["direction_slopes"] == pytest.approx([0.9, 1.0])
    assert st["direction_r2"] == pytest.approx([1.0, 1.0])
    assert st["bias_at_0"] == pytest.approx(0.1)  # mean of |0| and |0.2|
    inside = np.abs(levels) <= 1
    slope, r2 = fit_line(np.r_[levels[inside], levels[inside]],
                         np.r_[means[0, inside], means[1, inside]])
    assert st["slope_inside"] == pytest.approx(slope) and st["r2_inside"] == pytest.approx(r2)
    assert st["slope_inside"] == pytest.approx(0.95)
    assert st["realized_at_2"] == pytest.approx(np.mean([0.9, 0.9, 1.1, 0.9]))
    assert st["sample_scatter_inside"] == pytest.approx(0.1)


@pytest.fixture(scope="module")
def cases() -> dict[str, dict]:
    return {name: targeting_case(CASES[name], samples=60, perturb_contexts=8, seed=0)
            for name in (*TARGETABLE, "shaking-no-context")}


@pytest.mark.parametrize("name", TARGETABLE)
def test_the_writhe_can_be_targeted_within_the_demos_spread(cases, name):
    st = cases[name]["conditioned"]["stats"]
    assert SLOPE_RANGE[0] <= st["slope_inside"] <= SLOPE_RANGE[1], st
    assert st["r2_inside"] >= MIN_R2, st
    assert cases[name]["targetable"]
    # Asking for more writhe, the trajectory gets more along every direction.
    assert min(st["direction_slopes"]) > 0.5 and min(st["direction_r2"]) > 0.8


@pytest.mark.parametrize("name", TARGETABLE)
def test_perturb_moves_the_writhe_it_is_asked_to(cases, name):
    st = cases[name]["perturb"]["stats"]
    assert SLOPE_RANGE[0] <= st["slope_inside"] <= SLOPE_RANGE[1], st
    assert st["r2_inside"] >= MIN_R2, st


def test_shaking_without_context_is_reported_as_not_targetable(cases):
    assert cases["shaking-no-context"]["n_context"] == 0 and cases["shaking"]["n_context"] == 3
    assert not cases["shaking-no-context"]["targetable"]


#: Inside the spread only (the criterion's levels), 24 contexts: the cheap configuration.
CALIBRATED_LEVELS = (-1.0, -0.5, 0.0, 0.5, 1.0)


@pytest.fixture(scope="module")
def calibrated() -> dict[str, dict]:
    return {name: targeting_case(CASES[name], samples=24, levels=CALIBRATED_LEVELS,
                                 perturb_contexts=4, seed=0, calibrate=True) for name in CASES}


@pytest.mark.parametrize("name", [
    *TARGETABLE,
    pytest.param("shaking-no-context", marks=pytest.mark.xfail(
        strict=True, reason="shaking without context stays untargetable with calibration: its "
                            "writhe jumps with the side of an axis the paths pass at millimetres "
                            "(docs/design.md, Writhe targeting)")),
])
def test_calibrated_conditioning_meets_the_criterion_inside_the_spread(calibrated, name):
    """The issue's check on every scenario that has a writhe, with calibration."""
    r = calibrated[name]
    st = r["conditioned_calibrated"]["stats"]
    assert SLOPE_RANGE[0] <= st["slope_inside"] <= SLOPE_RANGE[1], st
    assert st["r2_inside"] >= MIN_R2, st
    assert r["targetable_calibrated"]
    pst = r["perturb_calibrated"]["stats"]
    assert SLOPE_RANGE[0] <= pst["slope_inside"] <= SLOPE_RANGE[1], pst
    assert pst["r2_inside"] >= MIN_R2, pst


@pytest.mark.parametrize("name", TARGETABLE)
def test_calibration_brings_every_direction_near_the_asked_gain(calibrated, name):
    """Calibrated, the perturb trajectories (conditional means) realise a gain near 1 along
    every direction (raw ones spread 0.40-1.71 over demo sets), and the conditional means land
    far closer to their targets than uncalibrated; not every target is reached (table-touch:
    about half the rows within 0.01 SD, docs/design.md, Writhe targeting)."""
    r = calibrated[name]
    st = r["conditioned_calibrated"]["stats"]
    gains = r["perturb_calibrated"]["stats"]["direction_slopes"]
    assert all(0.85 <= g <= 1.15 for g in gains), gains
    cal = r["conditioned_calibrated"]["calibration"]
    assert cal["converged"] >= 0.3 and cal["residual_median"] <= 0.2, cal
    assert cal["residual_median"] < 0.5 * cal["raw_residual_median"], cal
    # The raw run is measured on the same contexts and draws, beside it.
    assert r["conditioned"]["stats"]["slope_inside"] != st["slope_inside"]


def test_unconditioned_samples_do_not_follow_the_asked_writhe():
    """The control: the same measurement on baseline samples (which ignore the ask) gives a slope
    near zero, so the targeting slopes above are the conditioning's doing."""
    scenario = get_scenario("handwriting")
    demos = scenario.demos(None, np.random.default_rng([0, 0]))
    model = WritheProMP(**scenario.model_defaults, random_state=0).fit(
        list(demos.positions), None, times=list(demos.times))
    levels = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    mu = model.writhe_distribution().mean
    sd = np.sqrt(np.diag(model.writhe_distribution().cov))
    rng = np.random.default_rng(1)
    achieved = np.stack([[(model.writhe_vectors(model.sample(
        60, mode="baseline", rng=rng).positions)[:, j] - mu[j]) / sd[j] for _ in levels]
        for j in range(2)])
    st = targeting_stats(levels, achieved)
    assert abs(st["slope_inside"]) < 0.3


def test_targeting_writes_its_outputs(tmp_path):
    res = targeting(["handwriting"], samples=10, levels=(-1, 0, 1), directions=2,
                    perturb_contexts=2, seeds=(0, 1), out=tmp_path)
    saved = json.loads((tmp_path / "targeting.json").read_text())
    assert [c["case"] for c in saved["cases"]] == ["handwriting"]
    assert saved["over_seeds"][0]["seeds"] == [0, 1]
    spread = saved["over_seeds"][0]["conditioned"]
    assert len(spread["slope_per_seed"]) == 2
    assert spread["slope"] == [min(spread["slope_per_seed"]), max(spread["slope_per_seed"])]
    assert spread["r2"] == [min(spread["r2_per_seed"]), max(spread["r2_per_seed"])]
    assert np.asarray(saved["cases"][0]["conditioned"]["achieved"]).shape == (2, 3, 10)
    text = (tmp_path / "targeting.md").read_text()
    assert "Over 2 demo sets" in text and "Perturb" in text
    assert (tmp_path / "targeting.png").stat().st_size > 10_000
    assert res["cases"][0]["writhe_dim"] >= 2
    assert "conditioned_calibrated" not in saved["cases"][0]  # calibration is asked for


def test_calibrated_targeting_reports_both_side_by_side(tmp_path):
    res = targeting(["handwriting"], samples=4, levels=(-1, 0, 1, 2), directions=2,
                    perturb_contexts=2, seeds=(0, 1), out=tmp_path, calibrate=True)
    case = res["cases"][0]
    for key in ("conditioned", "perturb", "conditioned_calibrated", "perturb_calibrated"):
        assert np.asarray(case[key]["achieved"]).shape[:2] == (2, 4)
    assert 0 <= case["conditioned_calibrated"]["calibration"]["converged"] <= 1
    text = (tmp_path / "targeting.md").read_text()
    assert "Calibrated conditioning" in text and "calibrated: slope" in text
    assert res["over_seeds"][0]["targetable_calibrated"] in (0, 1, 2)


@pytest.mark.slow
def test_parallel_jobs_give_the_same_numbers():
    """A process pool (slow by the suite's convention): the numbers do not depend on jobs."""
    kw = {"samples": 4, "levels": (-1, 0, 1), "directions": 1, "perturb_contexts": 1,
          "seeds": (0, 1)}
    one = targeting(["handwriting"], **kw)
    two = targeting(["handwriting"], **kw, jobs=2)
    for a, b in zip(one["cases"] + one["over_seeds"], two["cases"] + two["over_seeds"],
                    strict=True):
        assert json.dumps(json_ready(a)) == json.dumps(json_ready(b))
    with pytest.raises(ScenarioInputError, match="jobs"):
        targeting(["handwriting"], jobs=0)


def test_bad_targeting_settings_are_refused():
    with pytest.raises(ScenarioInputError, match="unknown targeting case"):
        targeting(["cooking"])
    with pytest.raises(ScenarioInputError, match="two distinct values"):
        targeting(["handwriting"], levels=(1.0, 2.0))
