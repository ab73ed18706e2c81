"""Episodic REPS: dual, KL bound at the optimum, weighted ML, and learning on a toy problem."""

import numpy as np
import pytest
from scipy.optimize import approx_fprime, minimize_scalar

from model.errors import InsufficientDataError, InvalidInputError
from model.reps import reps_dual, reps_update, reps_weights


def test_dual_gradient_matches_finite_differences():
    rng = np.random.default_rng(0)
    rewards = rng.normal(size=20)
    for eta in (0.05, 0.3, 2.0):
        _, grad = reps_dual(eta, rewards, 0.5)
        numeric = approx_fprime([eta], lambda e: reps_dual(e[0], rewards, 0.5)[0], 1e-7)[0]
        assert grad == pytest.approx(numeric, rel=1e-4, abs=1e-6)


@pytest.mark.parametrize("epsilon", [0.1, 0.5, 1.0])
def test_kl_equals_epsilon_at_the_optimum(epsilon):
    rng = np.random.default_rng(1)
    rewards = rng.normal(size=20) * 3.0
    update = reps_update(rng.normal(size=(20, 4)), rewards, epsilon=epsilon)
    assert update.kl == pytest.approx(epsilon, rel=1e-4)
    assert update.weights.sum() == pytest.approx(1.0)


def test_optimum_matches_a_bounded_scalar_search():
    rng = np.random.default_rng(2)
    rewards = rng.normal(size=30)
    eta, _ = reps_weights(rewards, 0.5)
    ref = minimize_scalar(
        lambda e: reps_dual(e, rewards, 0.5)[0], bounds=(1e-4, 1e3), method="bounded",
        options={"xatol": 1e-10},
    )
    assert eta == pytest.approx(ref.x, rel=1e-4)


def _skewed_rewards(rng, n):
    """Log-normal rewards, or a bulk with one far outlier (both signs of skew)."""
    kind = rng.integers(3)
    if kind == 0:
        return rng.lognormal(0.0, rng.uniform(0.5, 3.0), n)
    if kind == 1:
        return -rng.lognormal(0.0, rng.uniform(0.5, 3.0), n)
    r = rng.normal(size=n)
    r[rng.integers(n)] += rng.choice([-1, 1]) * 10 ** rng.uniform(1, 4)
    return r


def test_kl_never_exceeds_epsilon_on_skewed_rewards():
    rng = np.random.default_rng(5)
    active = 0
    for _ in range(400):
        n = int(rng.integers(5, 60))
        rewards = _skewed_rewards(rng, n)
        epsilon = float(rng.uniform(0.1, 3.0))
        upd = reps_update(rng.normal(size=(n, 3)), rewards, epsilon=epsilon)
        assert upd.kl <= epsilon * (1 + 1e-3), (epsilon, upd.kl, upd.eta)
        greedy = np.log(n / np.sum(rewards == rewards.max()))
        if epsilon < greedy:  # the bound is active: met, not just respected
            active += 1
            assert upd.kl == pytest.approx(epsilon, rel=1e-6)
        else:
            assert upd.eta == 0.0 and upd.kl == pytest.approx(greedy)
        assert np.all(np.isfinite(upd.mean)) and np.all(np.isfinite(upd.cov))
    assert active > 300


def test_the_optimum_minimizes_the_dual():
    rng = np.random.default_rng(6)
    for _ in range(20):
        rewards, epsilon = _skewed_rewards(rng, 20), float(rng.uniform(0.1, 2.0))
        eta, _ = reps_weights(rewards, epsilon)
        if eta == 0.0:
            continue
        g = reps_dual(eta, rewards, epsilon)[0]
        for factor in (0.9, 0.99, 1.01, 1.1):
            assert reps_dual(eta * factor, rewards, epsilon)[0] >= g - 1e-12 * abs(g)


def test_generic_over_the_search_dimension():
    rng = np.random.default_rng(7)
    rewards = rng.normal(size=30)
    for dim in (1, 5, 40):
        upd = reps_update(rng.normal(size=(30, dim)), rewards, epsilon=0.5)
        assert upd.mean.shape == (dim,) and upd.cov.shape == (dim, dim)


def test_weighted_ml_matches_explicit_sums():
    rng = np.random.default_rng(3)
    samples = rng.normal(size=(20, 3))
    update = reps_update(samples, rng.normal(size=20), epsilon=0.5, regularization=0.0)
    d = update.weights
    mean = sum(di * x for di, x in zip(d, samples, strict=True))
    cov = sum(di * np.outer(x - mean, x - mean) for di, x in zip(d, samples, strict=True))
    np.testing.assert_allclose(update.mean, mean, atol=1e-12)
    np.testing.assert_allclose(update.cov, cov / (1 - d @ d), atol=1e-12)


def test_reps_climbs_a_quadratic_reward():
    rng = np.random.default_rng(4)
    goal = np.array([1.0, -2.0])
    mean, cov = np.zeros(2), np.eye(2)
    first = None
    for _ in range(15):
        x = rng.multivariate_normal(mean, cov, size=20)
        r = -np.sum((x - goal) ** 2, axis=1)
        first = r.mean() if first is None else first
        upd = reps_update(x, r, epsilon=0.5)
        mean, cov = upd.mean, upd.cov
    assert np.linalg.norm(mean - goal) < 0.2
    assert -np.sum((mean - goal) ** 2) > first


def test_equal_rewards_give_uniform_weights():
    eta, d = reps_weights(np.ones(5), 0.5)
    assert np.isinf(eta)
    np.testing.assert_allclose(d, 0.2)


def test_bad_input_is_refused():
    with pytest.raises(InsufficientDataError):
        reps_weights(np.array([1.0]), 0.5)
    with pytest.raises(InvalidInputError):
        reps_weights(np.array([1.0, np.nan]), 0.5)
    with pytest.raises(InvalidInputError):
        reps_weights(np.array([1.0, 2.0]), 0.0)
    with pytest.raises(InvalidInputError):
        reps_update(np.zeros((3, 2)), np.zeros(4))
