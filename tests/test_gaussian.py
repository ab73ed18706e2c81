"""Block Gaussian (Eq. (12)) and decontextualization (Eqs. (13)-(16))."""

import numpy as np
import pytest
from scipy import stats

from model.errors import InsufficientDataError, InvalidInputError, SingularCovarianceError
from model.gaussian import Gaussian, decontextualize


def random_spd(dim, rng):
    A = rng.normal(size=(dim, dim))
    return A @ A.T + 0.1 * np.eye(dim)


@pytest.mark.parametrize("seed", range(5))
def test_condition_matches_the_precision_matrix_route(seed):
    rng = np.random.default_rng(seed)
    d = 9
    mean, cov = rng.normal(size=d), random_spd(d, rng)
    g = rng.permutation(d)[: rng.integers(1, d)]  # arbitrary, non-contiguous given indices
    r = np.setdiff1d(np.arange(d), g)
    x_g = rng.normal(size=g.size)
    cond = Gaussian(mean, cov, regularization=0.0).condition({tuple(g): x_g})
    # Bishop (2.69)-(2.70): with the precision Lambda, Sigma_r|g = Lambda_rr^-1 and
    # mu_r|g = mu_r - Lambda_rr^-1 Lambda_rg (x_g - mu_g).
    P = np.linalg.inv(cov)
    cov_ref = np.linalg.inv(P[np.ix_(r, r)])
    mean_ref = mean[r] - cov_ref @ P[np.ix_(r, g)] @ (x_g - mean[g])
    np.testing.assert_allclose(cond.cov, cov_ref, atol=1e-9 * np.abs(cov_ref).max())
    np.testing.assert_allclose(cond.mean, mean_ref, atol=1e-9 * (1 + np.abs(mean_ref).max()))


def test_named_blocks_marginal_and_condition_keep_names():
    rng = np.random.default_rng(10)
    cov = random_spd(7, rng)
    gauss = Gaussian(np.arange(7.0), cov, blocks={"w": slice(0, 3), "s": [3, 4], "om": [5, 6]})
    m = gauss.marginal(["om", "w"])
    np.testing.assert_array_equal(m.mean, [5, 6, 0, 1, 2])
    np.testing.assert_array_equal(m.cov, cov[np.ix_([5, 6, 0, 1, 2], [5, 6, 0, 1, 2])])
    assert set(m.blocks) == {"w", "om"}
    np.testing.assert_array_equal(m.blocks["w"], [2, 3, 4])
    c = gauss.condition({"s": [0.5, -1.0]})
    assert set(c.blocks) == {"w", "om"} and c.dim == 5
    np.testing.assert_array_equal(c.blocks["om"], [3, 4])
    # Conditioning in two steps equals conditioning on both at once.
    both = gauss.condition({"s": [0.5, -1.0], "w": [1.0, 2.0, 3.0]})
    step = c.condition({"w": [1.0, 2.0, 3.0]})
    np.testing.assert_allclose(step.mean, both.mean, atol=1e-10)
    np.testing.assert_allclose(step.cov, both.cov, atol=1e-10)
    np.testing.assert_array_equal(gauss.marginal(slice(3, 5)).cov, cov[3:5, 3:5])


def test_sampling_reproduces_moments_and_seed():
    rng = np.random.default_rng(11)
    mean, cov = rng.normal(size=4), random_spd(4, rng)
    gauss = Gaussian(mean, cov)
    X = gauss.sample(20000, np.random.default_rng(0))
    sd = np.sqrt(np.diag(cov))
    assert np.all(np.abs(X.mean(axis=0) - mean) < 5 * sd / np.sqrt(20000))
    bound = 5 * np.sqrt(2.0 / 20000) * np.outer(sd, sd)
    assert np.all(np.abs(np.cov(X, rowvar=False) - cov) < bound)
    np.testing.assert_array_equal(X, gauss.sample(20000, np.random.default_rng(0)))


def test_sampling_a_rank_deficient_covariance():
    rng = np.random.default_rng(12)
    B = rng.normal(size=(5, 2))
    gauss = Gaussian(np.zeros(5), B @ B.T)  # rank 2: no Cholesky factor
    X = gauss.sample(5000, np.random.default_rng(1))
    assert np.linalg.matrix_rank(X, tol=1e-8) == 2
    np.testing.assert_allclose(np.cov(X, rowvar=False), B @ B.T, atol=0.1 * np.abs(B @ B.T).max())


def test_log_pdf_matches_scipy():
    rng = np.random.default_rng(13)
    mean, cov = rng.normal(size=3), random_spd(3, rng)
    x = rng.normal(size=(6, 3))
    ref = stats.multivariate_normal(mean, cov).logpdf(x)
    np.testing.assert_allclose(Gaussian(mean, cov, regularization=0.0).log_pdf(x), ref,
                               rtol=1e-12)
    assert Gaussian(mean, cov, regularization=0.0).log_pdf(x[0]) == pytest.approx(ref[0])


def test_fit_is_maximum_likelihood():
    X = np.random.default_rng(14).normal(size=(30, 4))
    g = Gaussian.fit(X, blocks={"a": [0, 1]})
    np.testing.assert_allclose(g.mean, X.mean(axis=0))
    np.testing.assert_allclose(g.cov, np.cov(X, rowvar=False, bias=True))
    assert "a" in g.blocks
    with pytest.raises(InsufficientDataError):
        Gaussian.fit(X[:1])


def test_regularizer_handles_rank_deficient_blocks():
    rng = np.random.default_rng(15)
    X = rng.normal(size=(4, 6))  # 4 samples in 6 dims: rank 3
    g = Gaussian.fit(X, regularization=1e-9)
    c = g.condition({tuple(range(5)): X[0, :5]})
    assert np.all(np.isfinite(c.mean)) and c.cov[0, 0] >= -1e-12
    with pytest.raises(SingularCovarianceError, match="regularization"):
        g.condition({tuple(range(5)): X[0, :5]}, regularization=0.0)


def test_decontextualize_removes_linear_context_dependence():
    rng = np.random.default_rng(16)
    n, d_w, d_s = 40, 6, 2
    s = rng.normal(size=(n, d_s))
    A = rng.normal(size=(d_s, d_w))
    omega = 1.0 + s @ A + 0.1 * rng.normal(size=(n, d_w))
    nu = decontextualize(omega, s, regularization=0.0)
    # Regressing nu on [1, s]: the slopes vanish, the intercept is the mean weight.
    design = np.c_[np.ones(n), s]
    coef = np.linalg.lstsq(design, nu, rcond=None)[0]
    np.testing.assert_allclose(coef[1:], 0.0, atol=1e-12)
    # The default relative jitter leaves slopes of that relative size.
    coef = np.linalg.lstsq(design, decontextualize(omega, s), rcond=None)[0]
    np.testing.assert_allclose(coef[1:], 0.0, atol=1e-8 * np.abs(A).max())
    np.testing.assert_allclose(nu.mean(axis=0), omega.mean(axis=0), atol=1e-12)
    # Eq. (15) written with an explicit inverse of the ML covariances.
    C = np.cov(np.c_[omega, s], rowvar=False, bias=True)
    gain = C[:d_w, d_w:] @ np.linalg.inv(C[d_w:, d_w:])
    np.testing.assert_allclose(nu, omega - (s - s.mean(axis=0)) @ gain.T, atol=1e-9)
    np.testing.assert_allclose(decontextualize(omega, s[:, 0]),
                               decontextualize(omega, s[:, :1]))


def test_decontextualize_names_bad_context_columns():
    rng = np.random.default_rng(17)
    w = rng.normal(size=(20, 3))
    s = rng.normal(size=(20, 3))
    with pytest.raises(SingularCovarianceError, match=r"column\(s\) \[1\] are constant"):
        decontextualize(w, np.c_[s[:, 0], np.full(20, 2.5), s[:, 1]])
    with pytest.raises(SingularCovarianceError, match=r"columns \[0, 2\] are collinear"):
        decontextualize(w, np.c_[s[:, 0], s[:, 1], 3 * s[:, 0] - 1])
    with pytest.raises(SingularCovarianceError, match="only 3 samples"):
        decontextualize(w[:3], s[:3])
    with pytest.raises(InvalidInputError, match="rows"):
        decontextualize(w, s[:10])
    with pytest.raises(InsufficientDataError):
        decontextualize(w[:1], s[:1])


def test_bad_input_raises():
    rng = np.random.default_rng(18)
    cov = random_spd(3, rng)
    with pytest.raises(InvalidInputError, match="symmetric"):
        Gaussian(np.zeros(3), cov + np.triu(np.ones((3, 3)), 1))
    with pytest.raises(InvalidInputError, match="match mean"):
        Gaussian(np.zeros(4), cov)
    with pytest.raises(InvalidInputError, match="NaN"):
        Gaussian([0.0, np.nan, 0.0], cov)
    g = Gaussian(np.zeros(3), cov, blocks={"a": [0], "b": [1, 2]})
    with pytest.raises(InvalidInputError, match="unknown block"):
        g.marginal("c")
    with pytest.raises(InvalidInputError, match="out of range"):
        g.marginal([0, 3])
    with pytest.raises(InvalidInputError, match="entries"):
        g.condition({"b": [1.0]})
    with pytest.raises(InvalidInputError, match="overlap"):
        g.condition({"b": [1.0, 2.0], (2,): [1.0]})
    with pytest.raises(InvalidInputError, match="every dimension"):
        g.condition({"a": [0.0], "b": [1.0, 2.0]})
    with pytest.raises(InvalidInputError, match="Generator"):
        g.sample(2, np.random.RandomState(0))
    with pytest.raises(InvalidInputError, match="last axis"):
        g.log_pdf(np.zeros(2))
