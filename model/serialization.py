"""Saving and loading a fitted :class:`~model.writhe_promp.WritheProMP` without pickle.

File format: one ``.npz`` (``numpy.savez``) holding float arrays plus ``meta``, a JSON string
(0-d unicode array), read back with ``allow_pickle=False``. ``meta`` has ``format``
(``"writhe-promp"``), ``version`` (1), ``params`` (the constructor arguments), ``promp``
(ProMP constructor arguments and ``n_dofs``), ``n_chunks``, ``has_context`` and ``blocks``
(name -> index list of the joint Gaussian). Arrays:

- ``promp_weights (n_demos, n_w)``, ``promp_mean (n_w,)``, ``promp_cov (n_w, n_w)``,
  ``promp_noise_cov (n_dofs, n_dofs)``, ``promp_times (n_steps,)`` (s),
  ``promp_duration ()`` (s);
- ``segments (n_segments, 2, 3)`` (m), ``mean_weights (n_w,)``, ``writhe (n_demos, d_w)``,
  ``w_mean``, ``w_scale (d_w,)``; with context ``contexts (n_demos, d_s)``, ``s_mean``,
  ``s_scale (d_s,)``;
- ``joint_mean (d,)``, ``joint_cov (d, d)``.

The segment-discovery diagnostics (``discovery_``) are not stored: a loaded model samples,
conditions and perturbs exactly like the saved one, and ``discovery_`` is None.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .basis import RBFBasis
from .errors import InvalidInputError
from .gaussian import Gaussian
from .promp import ProMP
from .writhe_joint import WritheJoint

if TYPE_CHECKING:
    from .writhe_promp import WritheProMP

__all__ = ["save_writhe_promp", "load_writhe_promp"]

_FORMAT, _VERSION = "writhe-promp", 1


def _params(obj) -> dict:
    names = [p for p in inspect.signature(type(obj).__init__).parameters if p != "self"]
    return {name: getattr(obj, name) for name in names}


def save_writhe_promp(model: WritheProMP, path: str | Path) -> None:
    """Write a fitted WritheProMP to ``path`` (an ``.npz`` file, see the module docstring)."""
    p = model.promp_
    meta = {
        "format": _FORMAT,
        "version": _VERSION,
        "params": model.get_params(),
        "promp": {**_params(p), "n_dofs": int(p.n_dofs_)},
        "n_chunks": int(model.n_chunks_),
        "has_context": model.contexts_ is not None,
        "blocks": {k: v.tolist() for k, v in model.joint_.gaussian.blocks.items()},
    }
    arrays = {
        "promp_weights": p.weights_,
        "promp_mean": p.mean_,
        "promp_cov": p.cov_,
        "promp_noise_cov": p.noise_cov_,
        "promp_times": p.times_,
        "promp_duration": np.asarray(p.duration_),
        "segments": model.segments_,
        "mean_weights": model.mean_weights_,
        "writhe": model.writhe_,
        "w_mean": model.joint_.w_mean,
        "w_scale": model.joint_.w_scale,
        "joint_mean": model.joint_.gaussian.mean,
        "joint_cov": model.joint_.gaussian.cov,
    }
    if model.contexts_ is not None:
        arrays.update(
            contexts=model.contexts_, s_mean=model.joint_.s_mean, s_scale=model.joint_.s_scale
        )
    with open(Path(path), "wb") as f:
        np.savez(f, meta=np.asarray(json.dumps(meta)), **arrays)


def _promp_from(meta: dict, a) -> ProMP:
    kwargs = {k: v for k, v in meta.items() if k != "n_dofs"}
    p = ProMP(**kwargs)
    p.basis_ = RBFBasis(p.n_basis, p.width)
    p.n_dofs_ = int(meta["n_dofs"])
    p.weights_, p.mean_, p.cov_ = a["promp_weights"], a["promp_mean"], a["promp_cov"]
    p.noise_cov_, p.times_ = a["promp_noise_cov"], a["promp_times"]
    p.duration_, p.n_steps_ = float(a["promp_duration"]), len(a["promp_times"])
    return p


def load_writhe_promp(path: str | Path) -> WritheProMP:
    """Read a WritheProMP written by :func:`save_writhe_promp`.

    Raises
    ------
    InvalidInputError
        If the file is not a writhe-promp file of a known version.
    """
    from .writhe_promp import WritheProMP

    with np.load(Path(path), allow_pickle=False) as f:
        a = {k: f[k] for k in f.files}
    try:
        meta = json.loads(str(a.pop("meta")))
    except (KeyError, ValueError) as exc:
        raise InvalidInputError(f"{path} is not a writhe-promp file (no JSON meta)") from exc
    if meta.get("format") != _FORMAT or meta.get("version") != _VERSION:
        raise InvalidInputError(
            f"{path}: format {meta.get('format')!r} version {meta.get('version')!r}, expected "
            f"{_FORMAT!r} version {_VERSION}"
        )
    model = WritheProMP(**meta["params"])
    model.promp_ = _promp_from(meta["promp"], a)
    model.discovery_ = None
    model.segments_, model.n_chunks_ = a["segments"], int(meta["n_chunks"])
    model.mean_weights_, model.writhe_ = a["mean_weights"], a["writhe"]
    ctx = meta["has_context"]
    model.contexts_ = a["contexts"] if ctx else None
    blocks = {k: np.asarray(v, dtype=int) for k, v in meta["blocks"].items()}
    model.joint_ = WritheJoint(
        Gaussian(a["joint_mean"], a["joint_cov"], blocks, regularization=0.0),
        a["w_mean"],
        a["w_scale"],
        a["s_mean"] if ctx else None,
        a["s_scale"] if ctx else None,
    )
    return model
