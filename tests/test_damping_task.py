"""The damping task's manipulability, factored in place, against the singular values."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.tasks import DampingTask


def test_manipulability_is_the_product_of_singular_values(robot):
    """Random configurations, near-singular Jacobians and a change of the task's row count
    (the factor's buffer is remade): ``w = prod(sigma_i)`` and the damping law on it."""
    rng = np.random.default_rng(1)
    damp = DampingTask(damping=1e-6, singular_damping=1e-2, manipulability_threshold=0.05)
    seen_below = seen_above = False
    for trial in range(300):
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        J = robot.jacobian(q)
        if trial % 3 == 0:  # two joints' columns almost alike: near a singularity
            J[:, 3] = J[:, 1] * (1.0 + 1e-3 * rng.standard_normal())
        if trial % 50 == 49:
            J = J[:3]  # translation only
        lam = damp.update(J)
        w = np.prod(np.linalg.svd(J, compute_uv=False))
        assert damp.manipulability == pytest.approx(w, rel=1e-9, abs=1e-12)
        w0 = damp.manipulability_threshold
        expected = 1e-6 + (1e-2 * (1.0 - damp.manipulability / w0) ** 2
                           if damp.manipulability < w0 else 0.0)
        assert lam == damp.value == pytest.approx(expected, rel=1e-12)
        seen_below |= damp.manipulability < w0
        seen_above |= damp.manipulability >= w0
    assert seen_below and seen_above


def test_lambda_at_leaves_the_value_and_an_exact_singularity_is_w_0(robot):
    damp = DampingTask(damping=1e-6, singular_damping=1e-2, manipulability_threshold=0.01)
    damp.update(robot.jacobian(robot.q_neutral))
    value = damp.value
    J = robot.jacobian(robot.q_neutral)
    J[:, 0] = 0.0
    J[0] = 0.0  # rank < 6: J J^T singular, the factorization fails
    assert damp.lambda_at(J) == pytest.approx(1e-6 + 1e-2)
    assert damp.manipulability == 0.0 and damp.value == value
