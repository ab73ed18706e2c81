"""A writhe ProMP's fitted state, its files, and the checks that make a loaded model consistent.

Each part (the ProMP, the joint Gaussian, the writhe basis) saves and restores its own state;
this module assembles them and checks that they fit together (shapes, dimensions, the context
block). :mod:`model.serialization` only handles the file format; nothing in a file is executed
(docs/design.md, "Model files").
"""

from __future__ import annotations

import numbers
from pathlib import Path
from typing import Self

import numpy as np

from .promp import ProMP
from .rest import REST_MODES
from .serialization import read_model_file, write_model_file
from .state import StateReader
from .writhe_basis import WritheBasis
from .writhe_joint import WritheJoint

__all__ = ["WritheState"]


class WritheState:
    """Persistence of :class:`~model.writhe_promp.WritheProMP` (a mixin): ``to_state``,
    ``from_state``, ``save`` and ``load``."""

    def to_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """The fitted state: JSON-able ``meta`` and float ``arrays`` (see :meth:`from_state`).

        ``random_state`` is stored only if it is an int (a Generator has no JSON form; a loaded
        model never refits).
        """
        self._check_fitted()
        params = self.get_params()
        if not isinstance(params["random_state"], int | type(None)):
            params["random_state"] = None
        meta = {"params": params, "n_chunks": self.n_chunks_,
                "writhe_explained": self.writhe_explained_}
        arrays = {"segments": self.segments_, "mean_weights": self.mean_weights_,
                  "chunk_writhe": self.chunk_writhe_}
        if self.contexts_ is not None:
            arrays |= {"contexts": self.contexts_, "context_gain": self.context_gain_,
                       "context_mean": self.context_mean_}
        for name, part in (("promp", self.promp_), ("joint", self.joint_),
                           ("basis", self.writhe_basis_)):
            part_meta, part_arrays = part.to_state()
            meta[name] = part_meta
            arrays |= {f"{name}.{k}": v for k, v in part_arrays.items()}
        return meta, arrays

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray]) -> Self:
        """A fitted model from :meth:`to_state`'s output, every field checked.

        Raises
        ------
        InvalidInputError
            Naming the field that is missing, inconsistent or out of range.
        """
        r = StateReader(meta, arrays, "model")
        model = cls(**_params(cls, r.value("params", dict)))
        parts = {}
        for name in ("promp", "joint", "basis"):
            prefix = f"{name}."
            parts[name] = (r.value(name, dict),
                           {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)})
        promp = ProMP.from_state(*parts["promp"])
        if promp.n_dofs_ not in (2, 3):
            raise r.fail(f"promp has {promp.n_dofs_} DoFs; a writhe model has 2 or 3")
        n_w, n_demos = len(promp.mean_), len(promp.weights_)
        segments = r.array("segments", (None, 2, 3))
        n_chunks = r.integer("n_chunks", 1, 100_000)
        chunks = r.array("chunk_writhe", (n_demos, n_chunks * len(segments)))
        basis = WritheBasis.from_state(*parts["basis"])
        if len(basis.mean) != chunks.shape[1]:
            raise r.fail(f"the writhe basis maps {len(basis.mean)} chunk-writhe components, "
                         f"the chunk writhe has {chunks.shape[1]}")
        joint = WritheJoint.from_state(*parts["joint"], n_w=n_w)
        if joint.d_w != basis.dim:
            raise r.fail(f"the joint holds a {joint.d_w}-D writhe, the basis gives {basis.dim}")
        contexts = gain = s_mean = None
        if joint.d_s:
            contexts = r.array("contexts", (n_demos, joint.d_s))
            gain = r.array("context_gain", (n_w, joint.d_s))
            s_mean = r.array("context_mean", (joint.d_s,))
        elif "contexts" in arrays:
            raise r.fail("contexts are stored but the joint has no context block")
        model.context_gain_, model.context_mean_ = gain, s_mean
        model.promp_, model.joint_, model.writhe_basis_ = promp, joint, basis
        model.discovery_ = None
        model.segments_, model.n_chunks_, model.contexts_ = segments, n_chunks, contexts
        model.mean_weights_ = r.array("mean_weights", (n_w,))
        model.chunk_writhe_ = chunks
        model.writhe_ = basis.transform(chunks)
        model.writhe_dim_ = basis.dim
        model.writhe_explained_ = r.number("writhe_explained", -1e-9, 1.0 + 1e-9)
        return model

    def save(self, path: str | Path) -> None:
        """Write the fitted model to ``path`` (.npz, no pickle; :mod:`model.serialization`)."""
        write_model_file(path, *self.to_state())

    @classmethod
    def load(cls, path: str | Path) -> Self:
        """Read a model written by :meth:`save`.

        Raises
        ------
        InvalidInputError
            If the file is empty, truncated, tampered or inconsistent (saying what is wrong).
        """
        return cls.from_state(*read_model_file(path))


def _params(cls: type, params: dict) -> dict:
    """Constructor arguments from a file, each of a type and range the estimator accepts."""
    r = StateReader(params, {}, "model params")
    known = set(cls().get_params())
    unknown = set(params) - known
    if unknown:
        raise r.fail(f"unknown parameters {sorted(unknown)}")
    out = {
        "n_basis": r.integer("n_basis", 1, 10_000),
        "n_levels": r.integer("n_levels", 2, 100_000),
        "margin": r.integer("margin", 1, 100_000),
        "tolerance": r.number("tolerance", 0.0),
        "ridge": r.number("ridge", 0.0),
        "cov_regularization": r.number("cov_regularization", 0.0),
        "regularization": r.number("regularization", 0.0),
        "rest": r.choice("rest", REST_MODES),
        "rest_order": r.integer("rest_order", 1, 2),
    }
    for key in ("n_chunks", "writhe_dim", "random_state"):
        v = r.value(key, (int, type(None)))
        if isinstance(v, numbers.Integral) and v < 0:
            raise r.fail(f"{key!r} must be >= 0, got {v}")
        out[key] = v
    return out
