"""MSA, the reward of Eq. (23) and sample diversity, against closed forms and brute force."""

import numpy as np
import pytest
from scipy.integrate import trapezoid

from model.errors import InsufficientDataError, InvalidInputError
from model.metrics import diversity, mean_positional_variance, mean_squared_acceleration, reward


def _circle(radius, omega, n=20001, duration=2 * np.pi):
    t = np.linspace(0, duration, n)
    pos = radius * np.c_[np.cos(omega * t), np.sin(omega * t), 0 * t]
    acc = -(omega**2) * pos
    return t, pos, acc


def test_msa_of_uniform_circular_motion_is_r2_omega4():
    _, _, acc = _circle(0.3, 2.0)
    assert mean_squared_acceleration(acc) == pytest.approx(0.3**2 * 2.0**4)


def test_msa_matches_a_time_integral_on_a_uniform_grid():
    t = np.linspace(0.0, 1.5, 3001)
    acc = np.c_[np.sin(3 * t), t**2, np.cos(t)]
    integral = trapezoid(np.sum(acc**2, axis=1), t) / (t[-1] - t[0])
    assert mean_squared_acceleration(acc) == pytest.approx(integral, rel=1e-3)


def test_msa_batches():
    rng = np.random.default_rng(0)
    acc = rng.normal(size=(4, 5, 50, 3))
    out = mean_squared_acceleration(acc)
    assert out.shape == (4, 5)
    assert out[2, 3] == pytest.approx(np.mean([a @ a for a in acc[2, 3]]))


def test_reward_eq_23():
    _, pos, acc = _circle(0.5, 1.0, n=4001)
    goal = np.array([2.0, 0.0, 0.0])
    # The circle's closest point to G = (2, 0, 0) is (0.5, 0, 0): distance 1.5.
    expected = -1.5 - (0.5**2 * 1.0**4) / 50.0
    assert reward(pos, acc, goal) == pytest.approx(expected, rel=1e-6)
    batch = reward(np.stack([pos, pos + 1.0]), np.stack([acc, 2 * acc]), goal)
    assert batch.shape == (2,)
    # Shifted by (1, 1, 1): closest point to G is brute-forced.
    d2 = np.min(np.linalg.norm(pos + 1.0 - goal, axis=1))
    assert batch[1] == pytest.approx(-d2 - 4 * 0.25 / 50.0)


def test_diversity_brute_force_and_covariance_identity():
    rng = np.random.default_rng(1)
    y = rng.normal(size=(7, 30, 3)).cumsum(axis=1)
    pairs = [
        np.sqrt(np.mean(np.sum((y[i] - y[j]) ** 2, axis=-1)))
        for i in range(7)
        for j in range(i + 1, 7)
    ]
    assert diversity(y) == pytest.approx(np.mean(pairs))
    sq = np.mean(np.square(pairs))
    covs = [np.trace(np.cov(y[:, t].T)) for t in range(30)]
    assert mean_positional_variance(y) == pytest.approx(np.mean(covs))
    assert sq == pytest.approx(2 * mean_positional_variance(y))


def test_identical_samples_have_no_diversity():
    y = np.repeat(np.linspace(0, 1, 20)[None, :, None] * np.ones(3), 5, axis=0)
    assert diversity(y) == 0.0
    assert mean_positional_variance(y) == 0.0


def test_bad_input():
    with pytest.raises(InvalidInputError, match="NaN"):
        mean_squared_acceleration(np.full((10, 3), np.nan))
    with pytest.raises(InvalidInputError, match="same shape"):
        reward(np.zeros((10, 3)), np.zeros((9, 3)), np.zeros(3))
    with pytest.raises(InvalidInputError, match="goal"):
        reward(np.zeros((10, 3)), np.zeros((10, 3)), np.zeros(2))
    with pytest.raises(InsufficientDataError, match="at least 2"):
        diversity(np.zeros((1, 10, 3)))
