"""Normalized Gaussian RBF basis and its phase derivatives."""

import numpy as np
import pytest

from model.basis import RBFBasis
from model.errors import InvalidInputError


@pytest.mark.parametrize("n_basis", [1, 5, 20])
def test_partition_of_unity(n_basis):
    phi, dphi, d2phi = RBFBasis(n_basis)(np.linspace(0, 1, 57))
    assert phi.shape == dphi.shape == d2phi.shape == (57, n_basis)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(dphi.sum(axis=1), 0.0, atol=1e-10)
    np.testing.assert_allclose(d2phi.sum(axis=1), 0.0, atol=1e-8)
    assert np.all(phi > 0)


@pytest.mark.parametrize("width", [None, 0.03, 0.3])
def test_derivatives_match_central_differences(width):
    basis = RBFBasis(12, width)
    z = np.linspace(-0.1, 1.1, 41)
    h = 1e-5
    phi, dphi, d2phi = basis(z)
    plus, minus = basis(z + h), basis(z - h)
    fd1 = (plus[0] - minus[0]) / (2 * h)
    fd2 = (plus[1] - minus[1]) / (2 * h)
    np.testing.assert_allclose(dphi, fd1, atol=1e-6 * np.abs(dphi).max())
    np.testing.assert_allclose(d2phi, fd2, atol=1e-6 * np.abs(d2phi).max())


def test_matches_movement_primitives_basis():
    mp = pytest.importorskip("movement_primitives.promp")
    n = 15
    ref = mp.ProMP(n_dims=1, n_weights_per_dim=n)
    z = np.linspace(0, 1, 80)
    ours = RBFBasis(n, width=RBFBasis.overlap_width(n))(z)[0]
    np.testing.assert_allclose(ours, ref._rbfs_1d_sequence(z.copy()).T, atol=1e-14)


def test_defaults_and_far_extrapolation_stay_finite():
    basis = RBFBasis()
    assert basis.n_basis == 20 and basis.sigma == pytest.approx(2 / 19)
    np.testing.assert_array_equal(basis.centers, np.linspace(0, 1, 20))
    out = RBFBasis(30, width=0.01)(np.array([-50.0, 0.5, 60.0]))
    assert all(np.all(np.isfinite(o)) for o in out)
    np.testing.assert_allclose(out[0][0, 0], 1.0)  # far left: all weight on the first RBF
    assert RBFBasis(3)(0.5)[0].shape == (1, 3)


@pytest.mark.parametrize("kw", [{"n_basis": 0}, {"n_basis": 2.5}, {"width": 0.0},
                                {"width": -1.0}, {"width": np.inf}])
def test_bad_configuration_raises(kw):
    with pytest.raises(InvalidInputError):
        RBFBasis(**kw)


def test_bad_phase_raises():
    with pytest.raises(InvalidInputError, match="NaN"):
        RBFBasis(5)(np.array([0.0, np.nan]))
    with pytest.raises(InvalidInputError, match="dimension"):
        RBFBasis(5)(np.zeros((2, 2)))
