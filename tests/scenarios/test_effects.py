"""The writhe's own effect: control pairing, equal-variance shrink, ratio statistics.

Closed-form cases: ratios of known means, the delta-method standard error against a Monte Carlo
of replicate tables, and the equal-variance shrink against the positional variance of the
samples the model draws.
"""

from __future__ import annotations

import numpy as np
import pytest

from model import mean_squared_acceleration
from model.metrics import mean_positional_variance
from scenarios.experiments.effects import (
    ModeSpec,
    effect_rows,
    equal_variance_beta,
    mode_specs,
    ratio_of_means,
)
from scenarios.pipeline.fit import fit_scenario_model
from scenarios.tasks.registry import get_scenario


@pytest.fixture(scope="module")
def feeding():
    scenario = get_scenario("feeding")
    model, _ = fit_scenario_model(scenario, np.random.default_rng(4))
    return scenario, model


def test_equal_variance_beta_closed_form():
    assert equal_variance_beta(1.0, 0.7) == 1.0  # writhe: nothing removed
    assert equal_variance_beta(0.0, 0.7) == pytest.approx(0.3)  # writhe-mean: 1 - e
    assert equal_variance_beta(0.5, 0.6) == pytest.approx(0.7)
    assert equal_variance_beta(0.3, 0.0) == 1.0  # a writhe that explains nothing
    assert equal_variance_beta(0.25, 1.0) == pytest.approx(0.25)  # one that explains all


def test_mode_specs_pair_every_writhe_mode_with_its_controls():
    specs = {s.label: s for s in mode_specs((0.25, 0.5), explained=0.6)}
    assert list(specs)[:4] == ["baseline", "mean", "shrunk(0.25)", "shrunk(0.5)"]
    assert (specs["writhe"].control, specs["writhe"].equal_variance) == ("baseline", "baseline")
    wm = specs["writhe-mean"]
    assert (wm.mode, wm.beta, wm.control) == ("writhe-mean", 0.0, "mean")
    assert specs[wm.equal_variance].beta == pytest.approx(0.4)
    t = specs["tempered(0.5)"]
    assert t.control == "shrunk(0.5)" and specs[t.equal_variance].beta == pytest.approx(0.7)
    assert specs[specs["tempered(0.25)"].equal_variance].beta == pytest.approx(0.55)
    # Every control is a row of the table, and every control is writhe-free.
    for s in specs.values():
        for c in (s.control, s.equal_variance):
            assert c is None or specs[c].mode in ("baseline", "mean", "shrunk")


def test_ratio_of_means_and_its_standard_error():
    r, se = ratio_of_means(np.array([1.0, 3.0]), np.array([4.0, 4.0, 4.0]))
    assert r == 0.5
    # se/r = sqrt(var(num)/n/mean^2 + 0): var([1, 3], ddof=1) = 2.
    assert se == pytest.approx(0.5 * np.sqrt(2 / 2 / 4))
    assert np.isnan(ratio_of_means(np.array([]), np.array([1.0]))[0])
    assert np.isnan(ratio_of_means(np.array([1.0]), np.array([2.0]))[1])


def test_the_standard_error_matches_the_spread_of_replicate_ratios():
    rng = np.random.default_rng(0)
    n = 200
    ratios, ses = [], []
    for _ in range(2000):
        num = rng.gamma(4.0, 0.05, n)  # MSA-like: positive, skewed
        den = rng.gamma(9.0, 0.03, n)
        r, se = ratio_of_means(num, den)
        ratios.append(r)
        ses.append(se)
    assert np.mean(ses) == pytest.approx(np.std(ratios), rel=0.08)
    assert np.mean(ratios) == pytest.approx(0.2 / 0.27, rel=0.01)


def test_effect_rows_on_a_closed_form_table():
    specs = [ModeSpec("baseline", "baseline", 1.0), ModeSpec("mean", "mean", 0.0),
             ModeSpec("shrunk(0.4)", "shrunk", 0.4),
             ModeSpec("writhe-mean", "writhe-mean", 0.0, "mean", "shrunk(0.4)")]
    msa = {"baseline": np.full(5, 2.0), "mean": np.full(5, 1.0),
           "shrunk(0.4)": np.full(5, 1.4), "writhe-mean": np.full(5, 1.6)}
    div = {"baseline": 0.1, "mean": 0.04, "shrunk(0.4)": 0.07, "writhe-mean": 0.05}
    exe = {"baseline": np.array([2.2, 2.2]), "mean": np.array([1.1, 1.1]),
           "shrunk(0.4)": np.array([1.5, 1.5]), "writhe-mean": np.array([2.0, 2.0])}
    (row,) = effect_rows(specs, msa, div, exe)
    assert row["mode"] == "writhe-mean" and row["control"] == "mean"
    assert row["control_msa_ratio"] == pytest.approx(1.0 / 1.6)
    assert row["control_msa_ratio_se"] == 0.0  # constant arrays: no sampling error
    assert row["control_diversity_ratio"] == pytest.approx(0.04 / 0.05)
    assert row["equal_variance_msa_ratio"] == pytest.approx(1.4 / 1.6)
    assert row["equal_variance_diversity_ratio"] == pytest.approx(0.07 / 0.05)
    assert row["control_executed_msa_ratio"] == pytest.approx(1.1 / 2.0)
    assert row["equal_variance_executed_msa_ratio"] == pytest.approx(1.5 / 2.0)


@pytest.mark.parametrize("beta", [0.0, 0.5])
def test_the_equal_variance_shrink_has_the_writhe_modes_positional_variance(feeding, beta):
    """equal_variance_beta against the samples: same positional variance at one context."""
    scenario, model = feeding
    ctx = scenario.sample_context(np.random.default_rng(1))
    n = 6000
    mode = "writhe-mean" if beta == 0.0 else "tempered"
    writhe = model.sample(n, ctx, mode=mode, beta=beta, rng=np.random.default_rng(2))
    b_eq = equal_variance_beta(beta, model.writhe_explained_)
    shrunk = model.sample(n, ctx, mode="shrunk", beta=b_eq, rng=np.random.default_rng(3))
    base = model.sample(n, ctx, mode="baseline", rng=np.random.default_rng(4))
    v_w, v_s, v_b = (mean_positional_variance(s.positions) for s in (writhe, shrunk, base))
    assert v_w == pytest.approx(v_s, rel=0.05)
    assert v_w < 0.95 * v_b  # the writhe mode did remove variance


def test_planned_msa_is_linear_in_the_shrink(feeding):
    """E[MSA] = mean_t ||Psi'' mu||^2 + beta tr(Psi'' Sigma Psi''^T) / T: linear in beta."""
    scenario, model = feeding
    ctx = scenario.sample_context(np.random.default_rng(5))
    msa = {b: np.mean(mean_squared_acceleration(model.sample(
        4000, ctx, mode="shrunk", beta=b, rng=np.random.default_rng(6)).accelerations))
        for b in (0.0, 0.3, 1.0)}
    assert msa[0.3] == pytest.approx(0.7 * msa[0.0] + 0.3 * msa[1.0], rel=0.02)
