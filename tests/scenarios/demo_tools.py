"""Functions the scenarios tests share to build and compare demonstration sets (not tests)."""

from __future__ import annotations

import numpy as np

from scenarios.demos.container import Demos

SYNTHETIC = ("feeding", "table-touch", "shaking")
N_DEMOS = 30


def n_demos_of(name: str) -> int:
    """Demonstrations drawn per task in these tests (LASA has 7 per shape)."""
    return 7 if name == "handwriting" else N_DEMOS


def finite_differences(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of samples ``y`` at times ``t`` (second-order differences)."""
    v = np.gradient(y, t, axis=0)
    return v, np.gradient(v, t, axis=0)


def assert_same_demos(a: Demos, b: Demos) -> None:
    """Bit-identical demonstration sets: times, positions, contexts, names and source."""
    assert a.n_demos == b.n_demos and a.source == b.source
    assert a.context_names == b.context_names
    for ta, tb, pa, pb in zip(a.times, b.times, a.positions, b.positions, strict=True):
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(pa, pb)
    if a.contexts is None:
        assert b.contexts is None
    else:
        np.testing.assert_array_equal(a.contexts, b.contexts)


def first_demos(demos: Demos, n: int) -> Demos:
    """The first ``n`` demonstrations of a set."""
    return Demos(
        demos.times[:n],
        demos.positions[:n],
        None if demos.contexts is None else demos.contexts[:n],
        demos.context_names,
        demos.source,
    )
