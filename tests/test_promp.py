"""ProMP (Eqs. (1)-(3)): fit, moments, derivatives, sampling, via-points, bad input."""

import numpy as np
import pytest

from model.basis import RBFBasis
from model.errors import InsufficientDataError, InvalidInputError, NotFittedError
from model.promp import ProMP


def smooth_demos(n_demos=12, n_steps=100, seed=0, duration=1.0):
    """Smooth 3-DoF demos (m) with random amplitudes and offsets, on a shared grid (s)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, duration, n_steps)
    z = t / duration
    demos = []
    for _ in range(n_demos):
        a, b, c = rng.normal(1, 0.1, 3)
        demos.append(np.c_[a * np.sin(np.pi * z), b * z**2 - 0.3 * z, c * np.cos(2 * z) + 0.1 * a])
    return t, np.stack(demos)


def test_fit_reconstructs_smooth_trajectories():
    t, Y = smooth_demos()
    promp = ProMP(n_basis=20, ridge=1e-10).fit(Y, t)
    assert promp.weights_.shape == (12, 60) and promp.mean_.shape == (60,)
    assert promp.cov_.shape == (60, 60) and promp.noise_cov_.shape == (3, 3)
    pos = promp.trajectory(promp.weights_, t)[0]
    np.testing.assert_allclose(pos, Y, atol=2e-4)
    np.testing.assert_allclose(promp.times_, t)
    assert promp.n_steps_ == 100 and promp.duration_ == pytest.approx(1.0)


@pytest.mark.parametrize("ridge", [1e-12, 1e-6])
def test_matches_movement_primitives_least_squares_route(ridge):
    mp = pytest.importorskip("movement_primitives.promp")
    t, Y = smooth_demos(n_demos=8, n_steps=90, seed=1)
    nb, reg = 15, 1e-6
    ours = ProMP(n_basis=nb, ridge=ridge, cov_regularization=reg,
                 width=RBFBasis.overlap_width(nb)).fit(Y, t)
    ref = mp.ProMP(n_dims=3, n_weights_per_dim=nb)
    W = np.array([ref.weights(t.copy(), y, lmbda=ridge) for y in Y])
    ref.from_weight_distribution(W.mean(axis=0), np.cov(W, rowvar=False, bias=True)
                                 + reg * np.eye(3 * nb))
    np.testing.assert_allclose(ours.weights_, W, atol=1e-9)
    np.testing.assert_allclose(ours.cov_, ref.weight_cov, atol=1e-9)
    np.testing.assert_allclose(ours.mean_trajectory(t)[0], ref.mean_trajectory(t.copy()),
                               atol=1e-9)
    np.testing.assert_allclose(ours.mean_trajectory(t)[1], ref.mean_velocities(t.copy()),
                               atol=1e-9)
    full = ref.cov_trajectory(t.copy())  # (3 * n_steps)^2, DoF-major
    per_step = np.stack([full[np.ix_(k + 90 * np.arange(3), k + 90 * np.arange(3))]
                         for k in range(90)])
    np.testing.assert_allclose(ours.trajectory_covariance(t, noise=False), per_step, atol=1e-9)


def test_via_point_matches_movement_primitives_conditioning():
    mp = pytest.importorskip("movement_primitives.promp")
    t, Y = smooth_demos(n_demos=10, seed=2)
    nb = 10
    ours = ProMP(n_basis=nb, width=RBFBasis.overlap_width(nb)).fit(Y, t)
    ref = mp.ProMP(n_dims=3, n_weights_per_dim=nb).from_weight_distribution(ours.mean_, ours.cov_)
    y, cov = np.array([1.1, 0.2, 0.9]), 1e-3 * np.eye(3)
    c_ours = ours.condition_via_points([(0.4, y, cov)])
    c_ref = ref.condition_position(y, cov, t=0.4, t_max=1.0)
    np.testing.assert_allclose(c_ours.mean_, c_ref.weight_mean, atol=1e-8)
    np.testing.assert_allclose(c_ours.cov_, c_ref.weight_cov, atol=1e-8)


def test_design_layout_and_covariance_through_the_design_matrix():
    t, Y = smooth_demos(seed=3)
    promp = ProMP(n_basis=8).fit(Y, t)
    rng = np.random.default_rng(0)
    w = rng.normal(size=24)
    tq = np.linspace(0, 1, 13)
    for k in range(3):
        Psi = promp.design(tq, derivative=k)
        assert Psi.shape == (13 * 3, 24)
        np.testing.assert_allclose((Psi @ w).reshape(13, 3), promp.trajectory(w, tq)[k],
                                   atol=1e-10)
        full = Psi @ promp.cov_ @ Psi.T
        blocks = np.stack([full[3 * s:3 * s + 3, 3 * s:3 * s + 3] for s in range(13)])
        extra = promp.noise_cov_ if k == 0 else 0.0
        np.testing.assert_allclose(promp.trajectory_covariance(tq, derivative=k),
                                   blocks + extra, atol=1e-9 * np.abs(blocks).max())


def test_derivatives_are_scaled_by_duration():
    t, Y = smooth_demos(seed=4, n_steps=400, duration=2.5)
    promp = ProMP(n_basis=20).fit(Y, t)
    assert promp.duration_ == pytest.approx(2.5)
    pos, vel, acc = promp.trajectory(promp.weights_[0], t)
    np.testing.assert_allclose(vel[5:-5], np.gradient(pos, t, axis=0)[5:-5],
                               atol=1e-4 * np.abs(vel).max())
    np.testing.assert_allclose(acc[5:-5], np.gradient(vel, t, axis=0)[5:-5],
                               atol=1e-3 * np.abs(acc).max())
    # Replaying over twice the duration halves velocities and quarters accelerations.
    _, vel2, acc2 = promp.trajectory(promp.weights_[0], 2 * t, duration=5.0)
    np.testing.assert_allclose(vel2, vel / 2, atol=1e-12)
    np.testing.assert_allclose(acc2, acc / 4, atol=1e-12)


def test_ragged_demos_with_their_own_times():
    t, Y = smooth_demos(n_demos=4, n_steps=100, seed=5)
    as_list = ProMP(n_basis=10).fit(list(Y), [t] * 4)
    as_array = ProMP(n_basis=10).fit(Y, t)
    np.testing.assert_allclose(as_list.weights_, as_array.weights_, atol=1e-13)
    # The same demos at other lengths and durations give (nearly) the same curves in phase.
    rng = np.random.default_rng(1)
    times, demos = [], []
    for k, n in enumerate((60, 100, 150, 230)):
        tk = np.sort(rng.uniform(0, 3.0 + k, n))
        tk = (tk - tk[0]) / (tk[-1] - tk[0]) * (3.0 + k)
        zk = tk / tk[-1]
        times.append(tk + 7.0)  # start times other than 0 are shifted away
        demos.append(np.interp(zk, t, Y[k, :, 0])[:, None] * [1.0, 2.0, 3.0])
    # A negligible ridge: this checks the phase mapping of ragged demos, not the ridge's bias.
    ragged = ProMP(n_basis=10, ridge=1e-8).fit(demos, times)
    assert ragged.duration_ == pytest.approx(np.mean([3.0, 4.0, 5.0, 6.0]))
    assert ragged.n_steps_ == round(np.mean([60, 100, 150, 230]))
    tq = np.linspace(0, ragged.duration_, 100)  # phase grid of the shared basis
    curves = ragged.trajectory(ragged.weights_, tq)[0]
    np.testing.assert_allclose(curves, Y[:, :, [0, 0, 0]] * [1.0, 2.0, 3.0], atol=2e-3)


def test_noise_covariance_is_the_ml_residual_covariance():
    t, Y = smooth_demos(n_demos=20, n_steps=200, seed=6)
    rng = np.random.default_rng(2)
    noisy = Y + rng.normal(size=Y.shape) * [0.01, 0.02, 0.005]
    promp = ProMP(n_basis=12).fit(noisy, t)
    resid = (noisy - promp.trajectory(promp.weights_, t)[0]).reshape(-1, 3)
    np.testing.assert_allclose(promp.noise_cov_, resid.T @ resid / len(resid), atol=1e-15)
    np.testing.assert_allclose(np.sqrt(np.diag(promp.noise_cov_)), [0.01, 0.02, 0.005],
                               rtol=0.05)


def test_sample_moments_match_analytic_moments():
    t, Y = smooth_demos(n_demos=15, seed=7)
    promp = ProMP(n_basis=10).fit(Y, t)
    tq = np.linspace(0, 1, 9)
    S = promp.sample(4000, rng=np.random.default_rng(3), times=tq)
    assert S.shape == (4000, 9, 3)
    cov = promp.trajectory_covariance(tq, noise=False)
    sd = np.sqrt(np.einsum("tdd->td", cov))
    mean = promp.mean_trajectory(tq)[0]
    # 5 standard errors of the mean and of the covariance estimate.
    assert np.all(np.abs(S.mean(axis=0) - mean) < 5 * sd / np.sqrt(4000))
    emp = np.einsum("std,ste->tde", S - mean, S - mean) / 4000
    bound = 5 * np.sqrt(2.0 / 4000) * np.einsum("td,te->tde", sd, sd)
    assert np.all(np.abs(emp - cov) < bound)
    again = promp.sample(4000, rng=np.random.default_rng(3), times=tq)
    np.testing.assert_array_equal(S, again)
    assert promp.sample_weights(5, rng=np.random.default_rng(0)).shape == (5, 30)


def test_via_points_are_passed_through():
    t, Y = smooth_demos(n_demos=10, seed=8, duration=2.0)
    promp = ProMP(n_basis=15).fit(Y, t)
    vps = [(0.5, np.array([0.8, 0.0, 1.0]), 1e-12), (1.6, np.array([0.7, 1.5, 0.8]), 0.0)]
    cond = promp.condition_via_points(vps)
    assert cond is not promp and np.all(promp.mean_ == ProMP(n_basis=15).fit(Y, t).mean_)
    tq = np.array([0.5, 1.6])
    np.testing.assert_allclose(cond.mean_trajectory(tq)[0], [v[1] for v in vps], atol=1e-5)
    var = np.einsum("tdd->td", cond.trajectory_covariance(tq, noise=False))
    assert np.all(var < 1e-8)
    samples = cond.sample(50, rng=np.random.default_rng(4), times=tq)
    np.testing.assert_allclose(samples, np.broadcast_to([v[1] for v in vps], samples.shape),
                               atol=1e-3)
    # A loose via-point (large covariance) barely moves the mean.
    loose = promp.condition_via_points([(1.0, np.zeros(3), 1e6 * np.eye(3))])
    np.testing.assert_allclose(loose.mean_, promp.mean_, atol=1e-5)


def test_curvature_needs_cartesian_dofs():
    t, Y = smooth_demos(seed=9)
    with pytest.raises(InvalidInputError, match="2 or 3 DoFs"):
        ProMP(5).fit(np.concatenate([Y, Y], axis=2), t).curvature()
    c = ProMP(10).fit(Y, t).curvature(radius_max=5.0)
    assert c.kappa.shape == (100,) and c.radius_max == 5.0


def test_not_fitted_raises():
    with pytest.raises(NotFittedError, match="fit"):
        ProMP().mean_trajectory()
    with pytest.raises(NotFittedError):
        ProMP().sample(3, rng=np.random.default_rng(0))


@pytest.mark.parametrize(
    ("demos", "times", "error", "match"),
    [
        (np.ones((1, 50, 2)), None, InsufficientDataError, ">= 2 demos"),
        (np.ones((3, 5, 2)), None, InsufficientDataError, "fewer than n_basis"),
        ([np.ones((50, 2)), np.ones((8, 2))], None, InsufficientDataError, r"demos\[1\]"),
        (np.ones((50, 2)), None, InvalidInputError, "3 dimension"),
        (np.full((3, 50, 2), np.nan), None, InvalidInputError, "NaN"),
        ([np.ones((50, 2)), np.ones((50, 3))], None, InvalidInputError, "DoFs"),
        (np.ones((3, 50, 2)), np.r_[np.arange(49.0), 48.0], InvalidInputError, "increasing"),
        (np.ones((3, 50, 2)), np.arange(40.0), InvalidInputError, "40 entries"),
        (np.ones((3, 50, 2)), np.r_[np.arange(49.0), np.inf], InvalidInputError, "NaN or inf"),
        ([np.ones((50, 2))] * 3, [np.arange(50.0)] * 2, InvalidInputError, "2 demos"),
    ],
)
def test_bad_demos_raise(demos, times, error, match):
    with pytest.raises(error, match=match):
        ProMP(n_basis=10).fit(demos, times)


def test_bad_queries_raise():
    t, Y = smooth_demos(seed=10)
    promp = ProMP(n_basis=10).fit(Y, t)
    with pytest.raises(InvalidInputError, match="outside"):
        promp.condition_via_points([(1.5, np.zeros(3), 0.1)])
    with pytest.raises(InvalidInputError, match="PSD"):
        promp.condition_via_points([(0.5, np.zeros(3), -np.eye(3))])
    with pytest.raises(InvalidInputError, match="last axis"):
        promp.condition_via_points([(0.5, np.zeros(2), 0.1)])
    with pytest.raises(InvalidInputError, match="empty"):
        promp.condition_via_points([])
    with pytest.raises(InvalidInputError, match="last axis"):
        promp.trajectory(np.zeros(29))
    with pytest.raises(InvalidInputError, match="increasing"):
        promp.mean_trajectory(np.array([0.0, 0.5, 0.2]))
    with pytest.raises(InvalidInputError, match="duration"):
        promp.mean_trajectory(duration=0.0)
    with pytest.raises(InvalidInputError, match="derivative"):
        promp.trajectory_covariance(t, derivative=3)
    with pytest.raises(InvalidInputError, match="Generator"):
        promp.sample(3, rng=0)


def test_via_points_in_any_order_equal_sequential_conditioning():
    t, Y = smooth_demos(n_demos=10, seed=11)
    promp = ProMP(n_basis=10).fit(Y, t)
    a = (0.8, np.array([0.5, 0.4, 0.9]), 1e-4 * np.eye(3))
    b = (0.2, np.array([0.6, 0.0, 1.0]), 1e-4)
    both = promp.condition_via_points([a, b])
    seq = promp.condition_via_points([b]).condition_via_points([a])
    np.testing.assert_allclose(both.mean_, seq.mean_, atol=1e-8)
    np.testing.assert_allclose(both.cov_, seq.cov_, atol=1e-10)
