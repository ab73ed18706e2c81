"""Plans that start and end at rest: detection, the constraint rows, the constrained fit, and
every sampling mode at rest to 1e-6 m/s."""

import numpy as np
import pytest
from scipy import linalg

from model.basis import RBFBasis
from model.errors import InvalidInputError
from model.promp import ProMP
from model.rest import demos_at_rest, rest_ends, rest_matrix, rest_null_space
from model.writhe_promp import MODES, WritheProMP
from scenarios import get_scenario


def _min_jerk_demos(n=8, rest=0.1, moving_start=False, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 3.0, 150)
    u = np.clip((t / 3.0 - rest) / (1 - 2 * rest), 0, 1)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    if moving_start:  # leaves at 0.13 of the path per second, arrives at rest
        s = 0.2 * (1 - (1 - t / 3.0) ** 2) + 0.8 * s
    ys = []
    for _ in range(n):
        goal = rng.normal(size=3) * 0.1 + [0.3, 0.2, 0.1]
        ys.append(np.outer(s, goal) + np.c_[0 * s, 0.05 * np.sin(np.pi * s), 0 * s]
                  + 5e-4 * rng.standard_normal((len(t), 3)))
    return [t] * n, ys


def test_rest_is_detected_from_the_demonstrations():
    assert demos_at_rest(*_min_jerk_demos()) == (True, True)
    assert demos_at_rest(*_min_jerk_demos(rest=0.0)) == (True, True)  # min-jerk starts at rest
    assert demos_at_rest(*_min_jerk_demos(moving_start=True)) == (False, True)
    times, ys = _min_jerk_demos(n=10)
    ys[0] = ys[0] + np.outer(np.linspace(0, 0.1, len(ys[0])), [1, 0, 0])  # one sloppy demo
    assert demos_at_rest(times, ys) == (True, True)  # 80 % suffice
    assert rest_ends("auto", *_min_jerk_demos(moving_start=True)) == ("end",)
    assert rest_ends("none", times, ys) == () and rest_ends("both", times, ys) == ("start", "end")
    with pytest.raises(InvalidInputError, match="rest"):
        rest_ends("maybe", times, ys)


def test_rest_rows_are_the_basis_derivatives_at_the_ends():
    basis = RBFBasis(12)
    H = rest_matrix(basis, 2, ("start", "end"), 2)
    assert H.shape == (2 * 2 * 2, 24)
    rng = np.random.default_rng(0)
    w = rng.normal(size=24)
    h = 1e-5
    z = np.array([0.0, 1.0])

    def y(zz):
        phi = basis(zz)[0]
        return np.stack([phi @ w[:12], phi @ w[12:]], axis=-1)  # (n, 2)

    # Central differences of the trajectory in phase (one-sided at the ends' outside).
    vel = (y(z + h) - y(z - h)) / (2 * h)
    acc = (y(z + h) - 2 * y(z) + y(z - h)) / h**2
    expected = np.concatenate([np.r_[vel[:, d], acc[:, d]] for d in range(2)])
    np.testing.assert_allclose(H @ w, expected, rtol=1e-5, atol=1e-4)
    N = rest_null_space(basis, ("start", "end"), 2)
    assert N.shape == (12, 8)
    np.testing.assert_allclose(N.T @ N, np.eye(8), atol=1e-12)
    np.testing.assert_allclose(rest_matrix(basis, 1, ("start", "end"), 2) @ N, 0, atol=1e-12)
    with pytest.raises(InvalidInputError, match="rest_order"):
        rest_matrix(basis, 1, ("start",), 3)


def test_the_constrained_fit_is_constrained_least_squares():
    """Against the KKT system of min ||Phi w - y||^2 + ridge ||w||^2 s.t. H w = 0."""
    times, ys = _min_jerk_demos()
    promp = ProMP(15, ridge=1e-6).fit(ys, times)
    assert promp.rest_ends_ == ("start", "end")
    phi = promp.basis_(times[0] / times[0][-1])[0]
    rows = rest_matrix(promp.basis_, 1, promp.rest_ends_, 2)
    kkt = np.block([[phi.T @ phi + 1e-6 * np.eye(15), rows.T],
                    [rows, np.zeros((len(rows), len(rows)))]])
    for k, y in enumerate(ys):
        for d in range(3):
            sol = linalg.solve(kkt, np.r_[phi.T @ y[:, d], np.zeros(len(rows))])
            np.testing.assert_allclose(promp.weights_[k, d * 15:(d + 1) * 15], sol[:15],
                                       atol=1e-8 * np.abs(sol[:15]).max())
    P = promp.weight_projector()
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    np.testing.assert_allclose(promp.rest_matrix() @ promp.cov_, 0, atol=1e-12)


def test_promp_samples_rest_and_rest_none_does_not():
    times, ys = _min_jerk_demos()
    for rest, at_rest in (("auto", True), ("none", False)):
        promp = ProMP(15, rest=rest).fit(ys, times)
        pos, vel, acc = promp.trajectory(promp.sample_weights(500, rng=np.random.default_rng(0)))
        ends = np.abs(np.stack([vel[:, [0, -1]], acc[:, [0, -1]]]))
        assert (ends.max() < 1e-6) == at_rest, (rest, ends.max())
    # Demonstrations that leave moving: "auto" leaves the start free.
    times, ys = _min_jerk_demos(moving_start=True)
    promp = ProMP(15).fit(ys, times)
    assert promp.rest_ends_ == ("end",)
    vel = promp.trajectory(promp.sample_weights(50, rng=np.random.default_rng(0)))[1]
    assert np.abs(vel[:, 0]).max() > 1e-3 and np.abs(vel[:, -1]).max() < 1e-6


@pytest.fixture(scope="module")
def feeding():
    scenario = get_scenario("feeding")
    demos = scenario.demos(None, np.random.default_rng(0))
    model = WritheProMP(**scenario.model_defaults, random_state=0).fit(
        list(demos.positions), demos.contexts, times=list(demos.times))
    return model, demos


def test_every_mode_starts_and_ends_at_rest(feeding):
    model, demos = feeding
    assert model.promp_.rest_ends_ == ("start", "end")
    # The demonstrations' own fits leave at 0.02-0.06 m/s without the constraint.
    free = ProMP(model.n_basis, rest="none").fit(list(demos.positions), list(demos.times))
    assert np.abs(free.trajectory(free.weights_)[1][:, 0]).max() > 0.01
    contexts = np.stack([get_scenario("feeding").sample_context(np.random.default_rng(i))
                         for i in range(200)])
    for mode in MODES:
        kw = {"writhe": model.writhe_[:1] * 1.05} if mode == "conditioned" else {}
        res = model.sample(200, contexts, mode=mode, beta=0.5, rng=np.random.default_rng(1),
                           **kw)
        for field in ("velocities", "accelerations"):
            ends = np.abs(getattr(res, field)[:, [0, -1]])
            assert ends.max() < 1e-6, (mode, field, ends.max())
    res = model.perturb(0, [-0.05, 0.05], demos.contexts[0])
    assert np.abs(res.velocities[:, [0, -1]]).max() < 1e-6
