"""Filtration of R(t): candidates against a brute-force peak analysis."""

import numpy as np
import pytest
from scipy.signal import find_peaks

from model.errors import InvalidInputError
from model.filtration import filtration_candidates


def _bumps(n, centers, heights, width, base=1.0):
    t = np.arange(n)
    bumps = zip(centers, heights, strict=True)
    return base + sum(h * np.exp(-0.5 * ((t - c) / width) ** 2) for c, h in bumps)


def _key_col(r, p):
    """Brute force: lowest value on the way from peak p to the nearest higher sample."""
    cols = []
    higher_left = np.flatnonzero(r[:p] > r[p])
    if len(higher_left):
        cols.append(r[higher_left[-1] : p + 1].min())
    higher_right = np.flatnonzero(r[p + 1 :] > r[p])
    if len(higher_right):
        cols.append(r[p : p + 2 + higher_right[0]].min())
    return max(cols) if cols else -np.inf


def _oracle(r, n_levels, margin):
    """Expected (index, max_level) of kept candidates, from Eqs. (17)-(18) and the definition."""
    span = r.max() - r.min()
    levels = np.linspace(r.min() + span / 20, r.max() - span / 20, n_levels)
    threshold = r.mean() + r.std()
    peaks, _ = find_peaks(r)
    out = []
    for p in peaks:
        below = levels[levels < r[p]]
        # A peak is its own run at eps iff key col <= eps < R[p].
        own = below[below >= _key_col(r, p)]
        if len(own) and own.max() >= threshold and margin <= p <= len(r) - 1 - margin:
            out.append((int(p), float(own.max())))
    return levels, threshold, out


def test_levels_follow_eq_18():
    r = _bumps(200, [100], [3.0], 8.0)
    filt = filtration_candidates(r, n_levels=40)
    span = r.max() - r.min()
    assert filt.levels[0] == pytest.approx(r.min() + 0.05 * span)
    assert filt.levels[-1] == pytest.approx(r.max() - 0.05 * span)
    assert len(filt.levels) == 40
    assert filt.threshold == pytest.approx(np.mean(r) + np.std(r))


def test_one_peak_is_one_candidate_not_two_crossings():
    r = _bumps(300, [140], [4.0], 10.0)
    filt = filtration_candidates(r, n_levels=60)
    assert [c.index for c in filt.candidates] == [140]
    # The global maximum is still crossed at the top level and lives from the bottom one.
    (c,) = filt.candidates
    assert c.max_level == pytest.approx(filt.levels[-1])
    assert c.birth_level == pytest.approx(filt.levels[0])
    assert c.persistence == pytest.approx(c.max_level - c.birth_level)


def test_low_peak_is_rejected_by_the_mean_plus_std_threshold():
    r = _bumps(400, [100, 300], [5.0, 0.4], 10.0)
    filt = filtration_candidates(r, n_levels=80)
    assert [c.index for c in filt.candidates] == [100]
    assert 300 in [c.index for c in filt.rejected]
    low = next(c for c in filt.rejected if c.index == 300)
    assert low.max_level < filt.threshold


def test_second_peak_birth_is_the_first_level_above_the_valley():
    r = _bumps(400, [120, 280], [5.0, 4.0], 20.0)
    filt = filtration_candidates(r, n_levels=100)
    assert [c.index for c in filt.candidates] == [120, 280]
    valley = r[120:281].min()
    second = filt.candidates[1]
    assert second.birth_level == pytest.approx(filt.levels[filt.levels >= valley][0])
    assert second.max_level == pytest.approx(filt.levels[filt.levels < r[280]][-1])


@pytest.mark.parametrize("seed", range(8))
def test_candidates_match_brute_force_on_random_profiles(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(150, 400))
    k = int(rng.integers(2, 9))
    r = _bumps(n, rng.uniform(0, n, k), rng.uniform(0.2, 3.0, k), rng.uniform(3, 15))
    r = r + 0.02 * rng.standard_normal(n)
    r = r - r.min() + 0.1
    n_levels = int(rng.integers(20, 120))
    levels, threshold, expected = _oracle(r, n_levels, margin=3)
    filt = filtration_candidates(r, n_levels=n_levels, margin=3)
    np.testing.assert_allclose(filt.levels, levels)
    assert filt.threshold == pytest.approx(threshold)
    got = [(c.index, c.max_level) for c in filt.candidates]
    assert [g[0] for g in got] == [e[0] for e in expected]
    np.testing.assert_allclose([g[1] for g in got], [e[1] for e in expected])
    assert len({c.index for c in filt.candidates}) == len(filt.candidates)


def test_plateau_of_clipped_radii_gives_its_middle():
    r = _bumps(200, [60], [2.0], 5.0)
    r[120:141] = 10.0  # a straight stretch whose radius was clipped
    filt = filtration_candidates(r)
    assert 130 in [c.index for c in filt.candidates]


def test_constant_and_monotone_profiles_have_no_candidates():
    flat = filtration_candidates(np.full(100, 2.5))
    assert flat.candidates == () and len(flat.levels) == 0
    ramp = filtration_candidates(np.linspace(1.0, 3.0, 100), margin=3)
    assert ramp.candidates == ()  # its only "peak" is the last sample


def test_threshold_is_always_reachable():
    # Mostly at its maximum with a few dips: mean + std lies above eps_max (the clipped radii of
    # a percentile clip did this), yet the highest peak must remain a candidate.
    r = np.full(200, 5.0)
    r[[40, 41, 42, 120, 121]] = 0.0
    mean_std = r.mean() + r.std()
    filt = filtration_candidates(r)
    assert mean_std > filt.levels[-1]
    assert filt.threshold == pytest.approx(filt.levels[-1])
    assert len(filt.candidates) >= 1


def test_log_scale_is_the_filtration_of_log_reported_in_units():
    rng = np.random.default_rng(4)
    r = np.exp(_bumps(300, [60, 150, 240], [3.0, 6.0, 1.5], 8.0, base=-2.0)
               + 0.01 * rng.standard_normal(300))
    lin, log = filtration_candidates(np.log(r)), filtration_candidates(r, log_scale=True)
    np.testing.assert_allclose(log.levels, np.exp(lin.levels))
    assert log.threshold == pytest.approx(np.exp(lin.threshold))
    assert [c.index for c in log.candidates] == [c.index for c in lin.candidates]
    np.testing.assert_allclose([c.max_level for c in log.candidates],
                               [np.exp(c.max_level) for c in lin.candidates])
    # On the linear scale the largest bump sets every level and hides the others.
    assert len(filtration_candidates(r).candidates) < len(log.candidates)


def test_bad_input():
    with pytest.raises(InvalidInputError, match="NaN"):
        filtration_candidates(np.array([1.0, np.nan, 2.0, 1.0]))
    with pytest.raises(InvalidInputError, match="> 0"):
        filtration_candidates(np.array([1.0, -2.0, 2.0, 1.0]), log_scale=True)
    assert filtration_candidates(np.array([1.0, -2.0, 2.0, 1.0, 0.5])).levels.size
    with pytest.raises(InvalidInputError, match="at least 3"):
        filtration_candidates(np.array([1.0, 2.0]))
    with pytest.raises(InvalidInputError, match="n_levels"):
        filtration_candidates(np.ones(10), n_levels=1)
