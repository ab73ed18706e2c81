"""Calibrated writhe conditioning: Newton's solve against maps whose inverse is known (linear,
a 1-D grid search), the flags of targets out of reach, the model's calibration against an
independent recomputation of the conditional mean's writhe, the law of the calibrated draws and
bad input. The targeting criterion with calibration: tests/scenarios/test_targeting.py."""

import numpy as np
import pytest

from model.errors import InvalidInputError
from model.writhe_calibration import newton_calibrate
from model.writhe_promp import WritheProMP
from scenarios.tasks.two_curl import two_curl_demos

# A linear response with gains like those measured uncalibrated (docs/design.md, "Writhe
# targeting": 0.40-1.71 per direction) and a coupling between the components.
GAIN = np.array([[0.4, 0.2, 0.0], [-0.1, 1.7, 0.3], [0.05, 0.0, 0.9]])
OFFSET = np.array([0.02, -0.01, 0.03])
SCALE = np.array([0.05, 0.02, 0.1])


def _linear(v, rows):
    return v @ GAIN.T + OFFSET


def test_a_linear_response_is_inverted_in_one_step():
    rng = np.random.default_rng(0)
    target = OFFSET + SCALE * rng.uniform(-0.3, 0.3, size=(20, 3))
    cal = newton_calibrate(_linear, target, SCALE, tol=1e-6, max_step=10.0)
    expected = np.linalg.solve(GAIN, (target - OFFSET).T).T  # the exact inverse
    np.testing.assert_allclose(cal.value, expected, atol=1e-8)
    np.testing.assert_allclose(cal.achieved, target, atol=1e-8)
    assert cal.converged.all() and (cal.iterations == 1).all()
    assert (cal.residual <= 1e-6).all() and (cal.raw_residual > 0.01).all()


def test_the_trust_region_takes_more_steps_but_gets_there():
    target = OFFSET + SCALE * np.array([[2.0, -2.0, 1.5]])
    cal = newton_calibrate(_linear, target, SCALE, tol=1e-6, max_step=1.0, max_iter=30)
    expected = np.linalg.solve(GAIN, (target - OFFSET)[0])
    np.testing.assert_allclose(cal.value[0], expected, atol=1e-7)
    # The full step is expected / SCALE - target / SCALE long; at most 1 per iteration.
    full = np.linalg.norm((expected - target[0]) / SCALE)
    assert cal.iterations[0] >= np.ceil(full) and cal.converged[0]


def test_newton_agrees_with_a_grid_search_on_a_saturating_response():
    """A 1-D writhe that saturates like the GLI beyond the spread: W(v) = 0.3 + 1.2 tanh(v)."""
    def realised(v, rows):
        return 0.3 + 1.2 * np.tanh(v)

    target = np.linspace(-0.6, 1.3, 9)[:, None]
    cal = newton_calibrate(realised, target, np.array([1.0]), tol=1e-4, max_iter=20)
    grid = np.linspace(-4, 4, 400_001)
    brute = grid[np.argmin(np.abs(realised(grid[:, None], None) - target.T), axis=0)]
    np.testing.assert_allclose(cal.value[:, 0], brute, atol=2e-4)
    assert cal.converged.all() and (cal.iterations <= 8).all()


def test_a_target_out_of_reach_is_flagged_with_the_closest_value_found():
    def realised(v, rows):
        return np.tanh(v)  # never reaches |w| >= 1

    target = np.array([[0.5], [2.0], [-3.0]])
    cal = newton_calibrate(realised, target, np.array([1.0]), tol=1e-3, max_iter=12)
    assert cal.converged.tolist() == [True, False, False]
    assert np.isfinite(cal.residual).all() and np.isfinite(cal.value).all()
    # The closest reachable writhe is +-1; what was found goes towards it and never back.
    assert cal.achieved[1, 0] > np.tanh(2.0) and cal.achieved[2, 0] < np.tanh(-3.0)
    assert (cal.residual <= cal.raw_residual).all()
    np.testing.assert_allclose(cal.residual, np.abs(cal.achieved - target)[:, 0])


def test_a_writhe_that_is_not_finite_is_flagged_never_nan():
    def realised(v, rows):
        out = v.copy()
        out[rows == 1] = np.nan  # e.g. a path through a segment
        return out

    cal = newton_calibrate(realised, np.array([[0.2], [0.4]]), np.array([1.0]))
    assert cal.converged.tolist() == [True, False]
    assert not np.isnan(cal.residual).any() and cal.residual[1] == np.inf
    assert cal.iterations[1] == 0 and cal.value[1, 0] == 0.4  # left at the asked value


def test_newton_refuses_bad_settings():
    ok = np.array([[0.1, 0.2, 0.3]])
    for kwargs, match in (({"tol": 0.0}, "tol"), ({"max_step": -1.0}, "max_step"),
                          ({"fd_step": np.nan}, "fd_step"), ({"max_iter": -1}, "max_iter")):
        with pytest.raises(InvalidInputError, match=match):
            newton_calibrate(_linear, ok, SCALE, **kwargs)
    with pytest.raises(InvalidInputError, match="scale"):
        newton_calibrate(_linear, ok, -SCALE)
    with pytest.raises(InvalidInputError, match="target"):
        newton_calibrate(_linear, np.array([[np.nan, 0.0, 0.0]]), SCALE)
    with pytest.raises(InvalidInputError):
        newton_calibrate(_linear, ok, SCALE[:2])


# ------------------------------------------------------------------ on a fitted model
@pytest.fixture(scope="module")
def data():
    return two_curl_demos(40, 200, rng=np.random.default_rng(0))


@pytest.fixture(scope="module")
def fitted(data):
    demos, contexts = data
    return WritheProMP(random_state=1).fit(demos, contexts)


def _mean_writhe(model, value, context):
    """W(Psi E[omega | v, s]) through the Gaussian's own conditioning (not the batched gain)."""
    omega = model.conditional(context, value).mean
    return model.writhe_vectors(model.trajectory(omega[None])[0], context)[0]


def _targets(model, context, c=1.0):
    mu = model.writhe_distribution(context).mean
    sd = np.sqrt(np.diag(model.writhe_distribution(context).cov))
    return mu + c * np.diag(sd)[:2]  # +c sigma along each of the two leading components


def test_the_calibrated_mean_trajectory_has_the_asked_writhe(fitted, data):
    ctx = data[1][3]
    target = _targets(fitted, ctx)
    cal = fitted.calibrate_writhe(target, ctx, tol=0.01)
    assert cal.converged.all()
    scale = fitted.joint_.w_scale
    for v, t in zip(cal.value, target, strict=True):
        got = _mean_writhe(fitted, v, ctx)
        assert np.max(np.abs(got - t) / scale) <= 0.01
    # Uncalibrated, asking for the target itself misses it by more.
    raw = max(np.max(np.abs(_mean_writhe(fitted, t, ctx) - t) / scale) for t in target)
    assert raw > 0.01 and np.all(cal.raw_residual > cal.residual)


def test_calibrated_draws_are_the_conditional_given_the_value_found(fitted, data):
    ctx = data[1][5]
    target = _targets(fitted, ctx, 0.5)[0]
    n = 3000
    res = fitted.sample(n, ctx, mode="conditioned", writhe=target, calibrate=True,
                        rng=np.random.default_rng(4))
    cal = res.calibration
    value = fitted.calibrate_writhe(target, ctx).value[0]
    np.testing.assert_allclose(cal.value, np.tile(value, (n, 1)), atol=1e-12)
    np.testing.assert_allclose(res.writhe, cal.value)
    np.testing.assert_allclose(cal.target, np.tile(target, (n, 1)))
    law = fitted.conditional(ctx, value)
    # Mean and covariance in the law's leading directions: z-scores of the mean and variance
    # ratios within their sampling error.
    evals, evecs = np.linalg.eigh(law.cov)
    top = evecs[:, -4:]
    proj = (res.weights - law.mean) @ top
    z = proj.mean(axis=0) / np.sqrt(evals[-4:] / n)
    ratio = proj.var(axis=0, ddof=1) / evals[-4:]
    assert np.all(np.abs(z) < 5) and np.all(np.abs(ratio - 1) < 6 * np.sqrt(2 / n))
    off = np.cov(proj.T)[np.triu_indices(4, 1)] / np.sqrt(np.outer(evals[-4:], evals[-4:])
                                                          )[np.triu_indices(4, 1)]
    assert np.all(np.abs(off) < 6 / np.sqrt(n))
    # Not the uncalibrated law: the conditioning value moved.
    assert np.max(np.abs(value - target) / fitted.joint_.w_scale) > 0.01


def test_calibrated_perturb_trajectories_have_the_asked_component(fitted, data):
    ctx = data[1][2]
    sd = np.sqrt(np.diag(fitted.writhe_distribution(ctx).cov))
    mu = fitted.writhe_distribution(ctx).mean
    deltas = np.array([-1.0, 0.5, 1.0]) * sd[0]
    res = fitted.perturb(0, deltas, ctx, calibrate=True)
    got = fitted.writhe_vectors(res.positions, ctx)[:, 0]
    assert res.calibration.converged.all()
    np.testing.assert_allclose(got, mu[0] + deltas, atol=0.01 * fitted.joint_.w_scale[0] + 1e-12)
    held = fitted.perturb(1, deltas, ctx, hold_others=True, calibrate=True)
    np.testing.assert_allclose(fitted.writhe_vectors(held.positions, ctx),
                               held.calibration.target, atol=0.011 * fitted.joint_.w_scale.max())


def test_calibration_refuses_bad_input(fitted, data):
    ctx = data[1][0]
    w = fitted.writhe_distribution(ctx).mean
    rng = np.random.default_rng(0)
    with pytest.raises(InvalidInputError, match="calibrate"):
        fitted.sample(5, ctx, mode="baseline", calibrate=True, rng=rng)
    with pytest.raises(InvalidInputError, match="tol"):
        fitted.calibrate_writhe(w, ctx, tol=0.0)
    with pytest.raises(InvalidInputError, match="max_iter"):
        fitted.calibrate_writhe(w, ctx, max_iter=-1)
    with pytest.raises(InvalidInputError, match="writhe"):
        fitted.calibrate_writhe(np.r_[w, 0.0], ctx)
    with pytest.raises(InvalidInputError, match="writhe"):
        fitted.calibrate_writhe(np.full_like(w, np.nan), ctx)
    with pytest.raises(InvalidInputError, match="rows"):
        fitted.calibrate_writhe(np.tile(w, (3, 1)), data[1][:2])


@pytest.mark.parametrize("with_context", [True, False])
def test_the_fast_writhe_of_weights_is_the_writhe_of_their_trajectories(fitted, data,
                                                                       with_context):
    model = fitted if with_context else WritheProMP(random_state=1).fit(data[0])
    rng = np.random.default_rng(3)
    ctx = data[1][:6] if with_context else None
    omega = model.sample(6, ctx, mode="baseline", rng=rng).weights
    slow = model.writhe_vectors(model.trajectory(omega)[0], ctx)
    np.testing.assert_allclose(model._realised(omega, ctx), slow, rtol=1e-9, atol=1e-12)
