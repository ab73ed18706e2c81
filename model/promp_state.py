"""A ProMP's fitted state as JSON-able metadata and float arrays, and back, every field checked.

The file format is :mod:`model.serialization`'s; this module only says what a ProMP holds and
what makes it consistent (docs/design.md, "Model files").
"""

from __future__ import annotations

from typing import Self

import numpy as np

from .basis import RBFBasis
from .rest import REST_MODES
from .state import StateReader

__all__ = ["PrompState"]


class PrompState:
    """State methods of :class:`~model.promp.ProMP` (a mixin): ``to_state`` and ``from_state``."""

    def to_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """The fitted state: JSON-able ``meta`` and float ``arrays`` (see :meth:`from_state`)."""
        self._check_fitted()
        meta = {
            "params": self.get_params(),
            "n_dofs": int(self.n_dofs_),
            "rest_ends": list(self.rest_ends_),
        }
        arrays = {
            "weights": self.weights_,
            "mean": self.mean_,
            "cov": self.cov_,
            "noise_cov": self.noise_cov_,
            "times": self.times_,
            "duration": np.asarray(self.duration_, dtype=float),
        }
        return meta, arrays

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray], what: str = "promp") -> Self:
        """A fitted ProMP from :meth:`to_state`'s output, every field checked.

        Raises
        ------
        InvalidInputError
            Naming the field that is missing, of the wrong type or shape, NaN/inf, out of
            range (durations <= 0, empty or non-increasing time grids, absurd sizes) or not a
            symmetric PSD covariance.
        """
        r = StateReader(meta, arrays, what)
        p = StateReader(r.value("params", dict), {}, f"{what} params")
        promp = cls(
            p.integer("n_basis", 1, 10_000),
            ridge=p.number("ridge", 0.0),
            cov_regularization=p.number("cov_regularization", 0.0),
            width=p.number("width", 0.0, allow_none=True),
            rest=p.choice("rest", REST_MODES),
            rest_order=p.integer("rest_order", 1, 2),
        )
        if promp.width is not None and promp.width <= 0:
            raise p.fail("'width' must be > 0")
        unknown = set(r.meta_values["params"]) - set(promp.get_params())
        if unknown:
            raise p.fail(f"unknown parameters {sorted(unknown)}")
        n_dofs = r.integer("n_dofs", 1, 1_000)
        n_w = n_dofs * promp.n_basis
        ends = r.value("rest_ends", list)
        if any(e not in ("start", "end") for e in ends) or len(set(ends)) != len(ends):
            raise r.fail(f"'rest_ends' must list distinct 'start'/'end', got {ends!r}")
        weights = r.array("weights", (None, n_w))
        if len(weights) < 2:
            raise r.fail("array 'weights' needs the weights of >= 2 demonstrations")
        duration = float(r.positive("duration", ()))
        times = r.increasing_times("times")
        if times[-1] > duration * (1 + 1e-9):
            raise r.fail(f"time grid ends at {times[-1]} s, after the duration {duration} s")
        promp.basis_ = RBFBasis(promp.n_basis, promp.width)
        promp.n_dofs_ = n_dofs
        promp.rest_ends_ = tuple(ends)
        promp.weights_ = weights
        promp.mean_ = r.array("mean", (n_w,))
        promp.cov_ = r.covariance("cov", n_w)
        promp.noise_cov_ = r.covariance("noise_cov", n_dofs)
        promp.times_, promp.duration_, promp.n_steps_ = times, duration, len(times)
        return promp
