"""The writhe model on the paper's tasks: stable segments, a narrow writhe, and a writhe that can
be asked for (targeting)."""

import logging

import numpy as np
import pytest

from model.writhe_promp import WritheProMP
from scenarios import get_scenario


def _fit(scenario, n_demos=None, seed=0):
    demos = scenario.demos(n_demos, np.random.default_rng(seed))
    model = WritheProMP(**scenario.model_defaults, random_state=seed).fit(
        list(demos.positions), demos.contexts, times=list(demos.times))
    return model, demos


@pytest.mark.parametrize("name", ["feeding", "table-touch"])
def test_segment_count_is_stable_over_demo_sets(name):
    """N in {10, 20, 30, 60} x five seeds: >= 80 % of the fits agree, all within +-1."""
    scenario = get_scenario(name)
    counts = np.array([len(_fit(scenario, n, seed)[0].segments_)
                       for n in (10, 20, 30, 60) for seed in range(5)])
    values, freq = np.unique(counts, return_counts=True)
    mode = values[np.argmax(freq)]
    assert freq.max() >= 0.8 * len(counts), dict(zip(values, freq, strict=True))
    assert np.all(np.abs(counts - mode) <= 1), counts


@pytest.mark.parametrize("name", ["feeding", "table-touch", "shaking", "handwriting"])
def test_default_writhe_is_narrow_and_explains_part_of_the_variance(name, caplog):
    scenario = get_scenario(name)
    with caplog.at_level(logging.WARNING, logger="model"):
        model, demos = _fit(scenario)
    assert caplog.text == ""  # the defaults never make the writhe degenerate
    n, d_s = demos.n_demos, 0 if demos.contexts is None else demos.contexts.shape[1]
    assert 1 <= model.writhe_dim_ <= max(1, n // 2 - d_s)
    if d_s < n / 2:
        assert model.writhe_dim_ + d_s <= n / 2
    assert 0.0 < model.writhe_explained_ < 1.0


def _targeting(model, context, directions=3, steps=(-1.0, -0.5, 0.0, 0.5, 1.0)):
    """Slope and R^2 of achieved against asked writhe, in standard deviations of p(w | s)."""
    p_w = model.writhe_distribution(context)
    sd = np.sqrt(np.diag(p_w.cov))
    asked, got = [], []
    for j in range(min(directions, model.writhe_dim_)):
        for c in steps:
            target = p_w.mean.copy()
            target[j] += c * sd[j]
            omega = model.conditional(context, target).mean  # the plan asked for
            w = model.writhe_vectors(model.trajectory(omega)[0], context)
            asked.append(c)
            got.append((w[j] - p_w.mean[j]) / sd[j])
    slope, intercept = np.polyfit(asked, got, 1)
    resid = np.asarray(got) - (slope * np.asarray(asked) + intercept)
    return slope, 1 - resid @ resid / np.sum((np.asarray(got) - np.mean(got)) ** 2)


# Shaking's context is its centre; without it (centre_as_context=False) the centre is unexplained
# (+-2 cm, against loops 2.5-4 cm across their short axis): demonstrations pass within millimetres
# of any axis through the loops, so that variant's writhe cannot be asked for (docs/design.md).
TARGETED = [("feeding", {}), ("table-touch", {}), ("handwriting", {}), ("shaking", {})]


@pytest.mark.parametrize(("name", "settings"), TARGETED)
def test_asking_for_a_writhe_within_the_demos_spread_gets_it(name, settings):
    scenario = get_scenario(name, **settings)
    model, demos = _fit(scenario)
    context = None if demos.contexts is None else demos.contexts.mean(axis=0)
    slope, r2 = _targeting(model, context)
    assert 0.7 <= slope <= 1.3 and r2 >= 0.8, (slope, r2)
