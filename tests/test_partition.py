"""Exact partition search: dynamic programming against the exhaustive power set (Eqs. (19)-(20))."""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from model.errors import InvalidInputError
from model.partition import (
    part_cost_table,
    partition_dp,
    partition_exhaustive,
    partition_fewest,
)
from model.segments import find_segments


def _random_table(rng, m):
    table = np.full((m + 2, m + 2), np.inf)
    iu = np.triu_indices(m + 2, k=1)
    # Part costs growing with the part's length, as residuals do, plus noise.
    table[iu] = (iu[1] - iu[0]) ** rng.uniform(1.0, 3.0) * rng.uniform(0.0, 1.0, len(iu[0]))
    return table


def frenet_curve(radius_of_s, torsion_of_s, length, n):
    """Integrate Frenet-Serret for a curve with prescribed R(s) and torsion (arc length s, m).

    Returns positions and a curvature-like record (kappa, radius, centres, normals, unit
    binormals, unit speed) built from the exact frame, independent of any finite differencing.
    """

    def rhs(s, x):
        t, nn, b = x[3:6], x[6:9], x[9:12]
        k, tau = 1.0 / radius_of_s(s), torsion_of_s(s)
        return np.concatenate([t, k * nn, -k * t + tau * b, -tau * nn])

    x0 = np.concatenate([np.zeros(3), [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    s = np.linspace(0.0, length, n)
    sol = solve_ivp(rhs, (0, length), x0, t_eval=s, rtol=1e-10, atol=1e-12, max_step=0.01)
    y, nn, b = sol.y[:3].T, sol.y[6:9].T, sol.y[9:12].T
    radius = radius_of_s(s)
    return y, SimpleNamespace(kappa=1.0 / radius, radius=radius, centers=y + radius[:, None] * nn,
                              normals=nn, binormals=b, speed=np.ones(len(s)))


def _structured_curve(rng, n_bumps, n=500):
    """Curls around a new axis after each straightening (a peak of R)."""
    length = 3.0 * (n_bumps + 1)
    peaks = (np.arange(n_bumps) + 1) * length / (n_bumps + 1) + rng.uniform(-0.3, 0.3, n_bumps)
    heights = rng.uniform(4.0, 8.0, n_bumps)

    def radius(s):
        s = np.asarray(s, dtype=float)
        bumps = zip(peaks, heights, strict=True)
        return 0.5 + sum(h * np.exp(-0.5 * ((s - p) / 0.08) ** 2) for p, h in bumps)

    # Torsion may switch at every peak, so a stretch curls about a new axis; a run of planar
    # stretches (torsion 0) shares one plane and needs no cut between them.
    taus = np.where(rng.random(n_bumps + 1) < 0.5, 0.0, rng.uniform(-1.5, 1.5, n_bumps + 1))

    def torsion(s):
        return taus[np.searchsorted(peaks, s)]

    return frenet_curve(radius, torsion, length, n)


@pytest.mark.parametrize("m", [0, 1, 2, 5, 8, 12])
def test_dp_matches_exhaustive_on_random_tables(m):
    rng = np.random.default_rng(100 + m)
    for _ in range(5 if m < 12 else 2):
        table = _random_table(rng, m)
        dp, ex = partition_dp(table), partition_exhaustive(table)
        assert dp.cuts == ex.cuts
        assert dp.cost == pytest.approx(ex.cost, rel=1e-12)
        np.testing.assert_allclose(dp.best_residual_per_k, ex.best_residual_per_k, rtol=1e-12)


def test_dp_cost_is_h_of_its_own_cuts():
    rng = np.random.default_rng(7)
    m = 9
    table = _random_table(rng, m)
    dp = partition_dp(table)
    bounds = (0, *dp.cuts, m + 1)
    d = sum(table[a, b] for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    assert dp.residual == pytest.approx(d)
    assert dp.cost == pytest.approx(d * (1 + len(dp.cuts) / m))


@pytest.mark.parametrize("n_bumps", [1, 4, 8, 12])
def test_dp_matches_exhaustive_on_structured_profiles(n_bumps):
    rng = np.random.default_rng(n_bumps)
    y, curv = _structured_curve(rng, n_bumps, n=40 * (n_bumps + 1))
    disc = find_segments(y, curv, random_state=0)
    assert len(disc.filtration.candidates) == n_bumps  # every straightening is a candidate
    ex = partition_exhaustive(disc.part_costs)
    np.testing.assert_allclose(disc.partition.best_residual_per_k, ex.best_residual_per_k,
                               rtol=1e-12)
    assert disc.partition.cuts_per_k == ex.cuts_per_k
    # Torsion switches at the peaks change the plane, so cutting pays off.
    assert len(disc.partition.cuts) >= 1


def test_fewest_rule_against_its_definition():
    rng = np.random.default_rng(7)
    for m in (3, 6, 9):
        table = _random_table(rng, m)
        ex = partition_exhaustive(table)
        d_k = ex.best_residual_per_k
        for budget in (0.0, *np.quantile(d_k, [0.2, 0.5, 0.9]), 2 * d_k.max()):
            got = partition_fewest(table, budget, band=0.3)
            bound = max(budget, 1.3**2 * d_k.min())
            k = min(k for k in range(m + 1) if d_k[k] <= bound)  # brute force
            assert got.cuts == ex.cuts_per_k[k] and got.rule == "fewest"
            assert got.residual == pytest.approx(d_k[k])
            assert got.cost == pytest.approx(d_k[k] * (1 + k / m))
    # The paper's penalty keeps cutting where the budget stops.
    table = np.full((6, 6), np.inf)
    iu = np.triu_indices(6, k=1)
    table[iu] = (iu[1] - iu[0]) ** 3.0  # every cut lowers D a little
    assert len(partition_dp(table).cuts) == 4
    assert partition_fewest(table, 200.0).cuts == ()


def test_an_oscillating_profile_of_one_plane_needs_no_cut():
    rng = np.random.default_rng(3)
    y, curv = frenet_curve(
        lambda s: 0.5 + 3.0 * np.sin(np.asarray(s) * 2.0) ** 8, lambda s: 0.0 * s, 9.0, 600
    )
    disc = find_segments(y, curv, random_state=rng)
    assert len(disc.filtration.candidates) >= 2
    assert disc.turning_filtration.candidates == ()  # planar: the osculating plane never turns
    assert disc.partition.cuts == ()  # planar curve: D = 0 for every subset, fewest cuts win
    assert disc.segments.shape == (1, 2, 3)


def test_ties_prefer_fewer_cuts():
    table = np.zeros((5, 5))
    assert partition_dp(table).cuts == () == partition_exhaustive(table).cuts


def test_part_cost_table_calls_each_part_once():
    calls = []
    table = part_cost_table(3, lambda i, j: calls.append((i, j)) or float(j - i))
    assert sorted(calls) == [(i, j) for i in range(5) for j in range(i + 1, 5)]
    assert table[1, 3] == 2.0 and np.isinf(table[3, 1])


def test_bad_tables():
    with pytest.raises(InvalidInputError, match="max_residual"):
        partition_fewest(np.zeros((3, 3)), -1.0)
    with pytest.raises(InvalidInputError, match="square"):
        partition_dp(np.zeros((3, 4)))
    bad = np.zeros((4, 4))
    bad[0, 2] = -1.0
    with pytest.raises(InvalidInputError, match=">= 0"):
        partition_exhaustive(bad)
    bad[0, 2] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        partition_dp(bad)
