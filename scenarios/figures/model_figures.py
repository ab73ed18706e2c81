"""Figures of a fitted writhe ProMP.

``plot_model(model, demos, out_dir)`` writes five PNGs (matplotlib's object-oriented API on the
Agg canvas):

- ``demos.png``: the demos with the ProMP mean and, with contexts, the decontextualized demos
  nu_k of Eqs. (13)-(16) around Y* (Sect. 3.1);
- ``radius_filtration.png``: R(t) of Y* with the filtration levels, the mean + std threshold,
  the candidates (size ~ persistence) and the chosen cuts (Sect. 3.2, Figs. 4-5);
- ``segments.png``: the demos, Y* and the writhe segments in 3-D (Fig. 9);
- ``perturbations.png``: step changes of the strongest writhe component of each segment
  (Figs. 12-13);
- ``samples.png``: samples of every mode against the data, with their MSA and diversity
  (Figs. 14-15, Sect. 4).

Command line: ``python -m scenarios figures [--scenario NAME] --out DIR`` fits the model on a
scenario's demonstrations (default: :func:`scenarios.tasks.two_curl.two_curl_demos`, with
contexts) and prints the written paths as JSON.
"""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from model.gaussian import decontextualize
from model.metrics import diversity, mean_squared_acceleration
from model.writhe_promp import WritheProMP
from scenarios.figures.canvas import save_png

__all__ = ["plot_model"]

logger = logging.getLogger(__name__)


def _xyz(p: np.ndarray) -> np.ndarray:
    return p if p.shape[-1] == 3 else np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], -1)


def _demos_plot(model: WritheProMP, demos: list[np.ndarray], path: Path) -> None:
    panels = 1 if model.contexts_ is None else 2
    fig = Figure(figsize=(6 * panels, 5))
    ax = fig.add_subplot(1, panels, 1, projection="3d")
    for d in demos:
        ax.plot(*d.T, color="gold", lw=0.7)
    mean = _xyz(model.promp_.mean_trajectory()[0])
    ax.plot(*mean.T, "k-", lw=2, label="ProMP mean")
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title="Demonstrations")
    ax.legend()
    if model.contexts_ is not None:
        nu = decontextualize(model.promp_.weights_, model.contexts_)
        ax = fig.add_subplot(1, 2, 2, projection="3d")
        for p in _xyz(model.trajectory(nu)[0]):
            ax.plot(*p.T, color="tab:purple", lw=0.7)
        ystar = _xyz(model.trajectory(model.mean_weights_)[0])
        ax.plot(*ystar.T, "k--", lw=2, label="Y*")
        ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)",
               title="Decontextualized demos (Eqs. 13-16)")
        ax.legend()
    fig.tight_layout()
    save_png(fig, path, dpi=110)


def _radius_plot(model: WritheProMP, path: Path) -> None:
    disc = model.discovery_
    filt = disc.filtration
    fig = Figure(figsize=(8, 4))
    ax = fig.add_subplot()
    ax.plot(disc.radius, "k-", lw=1.2, label="R(t) of Y*")
    for lvl in filt.levels[:: max(1, len(filt.levels) // 20)]:
        ax.axhline(lvl, color="tab:red", ls=":", lw=0.5)
    ax.axhline(filt.threshold, color="tab:orange", lw=1.0, label="mean + std")
    for c in filt.rejected:
        ax.plot(c.index, disc.radius[c.index], "x", color="0.5")
    for c in filt.candidates:
        size = 4 + 12 * c.persistence / max(np.ptp(disc.radius), 1e-12)
        ax.plot(c.index, disc.radius[c.index], "o", color="tab:blue", ms=size)
    for cut in disc.cut_indices:
        ax.axvline(cut, color="tab:green", lw=1.5)
    ax.set_yscale("log")  # the filtration of R runs on a log scale
    ax.set(xlabel="sample", ylabel="radius of curvature (m)", title="Filtration and cuts")
    ax.legend(loc="upper right")
    fig.tight_layout()
    save_png(fig, path, dpi=110)


def _segments_plot(model: WritheProMP, demos: list[np.ndarray], path: Path) -> None:
    fig = Figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for d in demos:
        ax.plot(*d.T, color="gold", lw=0.6, alpha=0.6)
    ystar = _xyz(model.trajectory(model.mean_weights_)[0])
    ax.plot(*ystar.T, "b--", lw=1.5, label="Y*")
    for seg in model.segments_:
        ax.plot(*seg.T, "k-", lw=3)
    if model.discovery_ is not None and len(model.discovery_.cut_indices):
        ax.scatter(*ystar[model.discovery_.cut_indices].T, color="tab:green", s=40, label="cuts")
    ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title="Writhe segments")
    ax.legend()
    save_png(fig, path, dpi=110)


def _perturbation_plot(model: WritheProMP, context, path: Path) -> None:
    n_seg = len(model.segments_)
    sd = model.chunk_writhe_.std(axis=0).reshape(-1, n_seg)
    fig = Figure(figsize=(6 * n_seg, 5))
    cmap = matplotlib.colormaps["coolwarm"]
    for j in range(n_seg):
        chunk = int(np.argmax(sd[:, j]))
        deltas = np.linspace(-2, 2, 5) * sd[chunk, j]
        res = model.perturb((chunk, j), deltas, context=context)
        ax = fig.add_subplot(1, n_seg, j + 1, projection="3d")
        for d, p in zip(deltas, _xyz(res.positions), strict=True):
            ax.plot(*p.T, color=cmap(0.5 + d / (4 * sd[chunk, j] + 1e-300)))
        ax.plot(*model.segments_[j].T, "k-", lw=3)
        ax.set_title(f"chunk {chunk} vs segment {j}: delta in +-2 sd")
    save_png(fig, path, dpi=110)


def _samples_plot(model: WritheProMP, demos: list[np.ndarray], context, path: Path,
                  seed: int) -> dict:
    modes = [("baseline", 1.0), ("writhe", 1.0), ("writhe-mean", 1.0), ("tempered", 0.5)]
    fig = Figure(figsize=(5 * len(modes), 5))
    stats = {}
    for i, (mode, beta) in enumerate(modes):
        res = model.sample(200, context, mode=mode, beta=beta,
                           rng=np.random.default_rng([seed, i]))
        msa = mean_squared_acceleration(res.accelerations)
        stats[mode] = {"msa_mean": float(msa.mean()), "diversity_m": diversity(res.positions)}
        ax = fig.add_subplot(1, len(modes), i + 1, projection="3d")
        for d in demos:
            ax.plot(*d.T, color="gold", lw=0.6)
        for p in _xyz(res.positions[:15]):
            ax.plot(*p.T, "r--", lw=0.7)
        name = mode if mode != "tempered" else f"tempered beta={beta}"
        ax.set_title(f"{name}\nMSA {msa.mean():.3g}, diversity {stats[mode]['diversity_m']:.3g} m")
    save_png(fig, path, dpi=110)
    return stats


def plot_model(model: WritheProMP, demos, out_dir, context=None, seed: int = 0) -> dict:
    """Write the four figures of a fitted model (module docstring) to ``out_dir``.

    Parameters
    ----------
    model : WritheProMP
        Fitted; the filtration figure needs ``discovery_`` (absent after ``load``: skipped).
    demos : array_like (n_demos, n_steps, n_dofs), list of (n_steps_i, n_dofs), or Demos
        The demonstrations (any lengths), drawn in yellow.
    out_dir : str or Path
        Created if missing.
    context : array_like, shape (n_context,), optional
        Context for the perturbations and samples; default the first demo's when the model
        has contexts.
    seed : int
        Seeds the samples drawn for the figures.

    Returns
    -------
    dict
        ``{"figures": {name: path}, "samples": {mode: {"msa_mean", "diversity_m"}}}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demos = [_xyz(np.asarray(d, dtype=float)) for d in getattr(demos, "positions", demos)]
    if context is None and model.contexts_ is not None:
        context = model.contexts_[0]
    figs = {"demos": out / "demos.png"}
    _demos_plot(model, demos, figs["demos"])
    if model.discovery_ is not None:
        figs["radius_filtration"] = out / "radius_filtration.png"
        _radius_plot(model, figs["radius_filtration"])
    else:
        logger.info("model has no discovery_ (loaded from file): filtration figure skipped")
    figs["segments"] = out / "segments.png"
    _segments_plot(model, demos, figs["segments"])
    figs["perturbations"] = out / "perturbations.png"
    _perturbation_plot(model, context, figs["perturbations"])
    figs["samples"] = out / "samples.png"
    stats = _samples_plot(model, demos, context, figs["samples"], seed)
    return {"figures": {k: str(v) for k, v in figs.items()}, "samples": stats}
