"""Figures of a fitted writhe ProMP.

``plot_model(model, demos, out_dir)`` writes five PNGs (matplotlib's object-oriented API on the
Agg canvas). Paths are drawn as :mod:`scenarios.figures.paths` does: a planar set (the
handwriting board) in its plane, any other in 3-D with equal scales, helper lines clipped to the
paths' box; every series is named in a legend or colour bar.

- ``demos.png``: the demos with the ProMP mean and, with contexts, the decontextualized demos
  nu_k of Eqs. (13)-(16) around Y* (Sect. 3.1);
- ``radius_filtration.png``: R(t) of Y* with the filtration levels, the mean + std threshold,
  the candidates (size ~ persistence) and the chosen cuts (Sect. 3.2, Figs. 4-5);
- ``segments.png``: the demos, Y* and the writhe segments (Fig. 9);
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
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from model.gaussian import decontextualize
from model.metrics import diversity, mean_squared_acceleration
from model.writhe_promp import WritheProMP
from scenarios.figures.canvas import save_png
from scenarios.figures.paths import PathView, as_xyz

__all__ = ["plot_model"]

logger = logging.getLogger(__name__)


def _demos_plot(model: WritheProMP, demos: list[np.ndarray], path: Path) -> None:
    mean = as_xyz(model.promp_.mean_trajectory()[0])
    panels = [("Demonstrations", demos, "tab:olive", f"demonstrations ({len(demos)})",
               mean, "-", "ProMP mean")]
    if model.contexts_ is not None:
        nu = decontextualize(model.promp_.weights_, model.contexts_)
        nu_paths = list(as_xyz(model.trajectory(nu)[0]))
        ystar = as_xyz(model.trajectory(model.mean_weights_)[0])
        panels.append(("Decontextualized demos (Eqs. 13-16)", nu_paths, "tab:purple",
                       "decontextualized demos ν_k", ystar, "--", "Y*, their mean"))
    view = PathView.of([p for panel in panels for p in (*panel[1], panel[4])])
    fig = Figure(figsize=(6 * len(panels), 5.2))
    for i, (title, paths, colour, label, centre, style, centre_label) in enumerate(panels):
        ax = view.add_axes(fig, 1, len(panels), i + 1)
        for k, d in enumerate(paths):
            view.plot(ax, d, color=colour, lw=0.7, alpha=0.7, label=label if k == 0 else None)
        view.plot(ax, centre, "k", ls=style, lw=2, label=centre_label)
        ax.set_title(_with_plane(title, view))
        ax.legend(loc="upper left", fontsize=8)
    view.finish(fig)
    save_png(fig, path, dpi=110)


def _radius_plot(model: WritheProMP, path: Path) -> None:
    disc = model.discovery_
    filt = disc.filtration
    t = model.promp_.times_
    fig = Figure(figsize=(8.5, 4.2))
    ax = fig.add_subplot()
    step = max(1, len(filt.levels) // 20)
    for k, lvl in enumerate(filt.levels[::step]):
        ax.axhline(lvl, color="tab:red", ls=":", lw=0.5,
                   label=f"filtration levels ε (every {step}th, Eq. 18)" if k == 0 else None)
    ax.plot(t, disc.radius, "k-", lw=1.2, label="R(t) of Y*")
    ax.axhline(filt.threshold, color="tab:orange", lw=1.0, label="threshold mean(R) + std(R)")
    for k, c in enumerate(filt.rejected):
        ax.plot(t[c.index], disc.radius[c.index], "x", color="0.4",
                label="candidates below the threshold" if k == 0 else None)
    span = max(np.ptp(disc.radius), 1e-12)
    for k, c in enumerate(filt.candidates):
        ax.plot(t[c.index], disc.radius[c.index], "o", color="tab:blue",
                ms=4 + 12 * c.persistence / span,
                label="kept candidates (size: persistence)" if k == 0 else None)
    for k, cut in enumerate(disc.cut_indices):
        ax.axvline(t[cut], color="tab:green", lw=1.5,
                   label="chosen cuts (Eq. 19)" if k == 0 else None)
    ax.set_yscale("log")  # the filtration of R runs on a log scale
    ax.set(xlabel="t (s), mean demonstration time", ylabel="radius of curvature R (m)",
           title="Radius of curvature of Y*, filtration and cuts (Sect. 3.2)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    save_png(fig, path, dpi=110)


def _segments_plot(model: WritheProMP, demos: list[np.ndarray], path: Path) -> None:
    ystar = as_xyz(model.trajectory(model.mean_weights_)[0])
    view = PathView.of([*demos, ystar])
    fig = Figure(figsize=(7, 6))
    ax = view.add_axes(fig, 1, 1, 1)
    for k, d in enumerate(demos):
        view.plot(ax, d, color="tab:olive", lw=0.6, alpha=0.5,
                  label=f"demonstrations ({len(demos)})" if k == 0 else None)
    view.plot(ax, ystar, "b--", lw=1.5, label="Y*, mean decontextualized trajectory")
    view.helper_lines(ax, model.segments_, "writhe segments (Eq. 21), clipped to the view",
                      color="k", lw=3)
    if model.discovery_ is not None and len(model.discovery_.cut_indices):
        view.scatter(ax, ystar[model.discovery_.cut_indices], color="tab:green", s=40,
                     label="cuts (Eq. 19)", zorder=5)
    ax.set_title(_with_plane(f"Writhe segments ({len(model.segments_)})", view))
    ax.legend(loc="upper left", fontsize=8)
    view.finish(fig)
    save_png(fig, path, dpi=110)


def _perturbation_plot(model: WritheProMP, context, path: Path) -> None:
    n_seg = len(model.segments_)
    sd = model.chunk_writhe_.std(axis=0).reshape(-1, n_seg)
    steps = np.linspace(-2, 2, 5)
    runs = []
    for j in range(n_seg):
        chunk = int(np.argmax(sd[:, j]))
        res = model.perturb((chunk, j), steps * sd[chunk, j], context=context)
        runs.append((j, chunk, as_xyz(res.positions)))
    view = PathView.of([p for *_, positions in runs for p in positions])
    cmap, norm = matplotlib.colormaps["coolwarm"], Normalize(steps[0], steps[-1])
    fig = Figure(figsize=(5.5 * n_seg + 1.5, 5))
    for j, chunk, positions in runs:
        ax = view.add_axes(fig, 1, n_seg, j + 1)
        for step, p in zip(steps, positions, strict=True):
            view.plot(ax, p, color=cmap(norm(step)), lw=1.2)
        view.helper_lines(ax, model.segments_[j : j + 1], f"writhe segment {j}", color="k", lw=3)
        ax.set_title(f"writhe component (chunk {chunk}, segment {j})")
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle("Writhe perturbations (Figs. 12-13): one component stepped, the rest follow"
                 + (f" ({view.plane_note()})" if view.planar else ""))
    view.finish(fig, (ScalarMappable(norm, cmap),
                      "change of the component (sd of the demos' writhe)"))
    save_png(fig, path, dpi=110)


def _samples_plot(model: WritheProMP, demos: list[np.ndarray], context, path: Path,
                  seed: int) -> dict:
    modes = [("baseline", 1.0), ("writhe", 1.0), ("writhe-mean", 1.0), ("tempered", 0.5)]
    n_drawn, n_shown = 200, 15
    stats, drawn = {}, []
    for i, (mode, beta) in enumerate(modes):
        res = model.sample(n_drawn, context, mode=mode, beta=beta,
                           rng=np.random.default_rng([seed, i]))
        msa = mean_squared_acceleration(res.accelerations)
        stats[mode] = {"msa_mean": float(msa.mean()), "diversity_m": diversity(res.positions)}
        drawn.append(as_xyz(res.positions[:n_shown]))
    view = PathView.of([*demos, *(p for paths in drawn for p in paths)])
    fig = Figure(figsize=(5 * len(modes), 5.4))
    for i, ((mode, beta), paths) in enumerate(zip(modes, drawn, strict=True)):
        ax = view.add_axes(fig, 1, len(modes), i + 1)
        for k, d in enumerate(demos):
            view.plot(ax, d, color="tab:olive", lw=0.6, alpha=0.6,
                      label=f"demonstrations ({len(demos)})" if k == 0 else None)
        for k, p in enumerate(paths):
            view.plot(ax, p, "r--", lw=0.7,
                      label=f"samples ({n_shown} of {n_drawn})" if k == 0 else None)
        name = mode if mode != "tempered" else f"tempered beta={beta}"
        ax.set_title(f"{name}\nMSA {stats[mode]['msa_mean']:.3g} m²/s⁴, "
                     f"diversity {stats[mode]['diversity_m']:.3g} m", fontsize=10)
        ax.legend(loc="upper left", fontsize=7)
    if view.planar:
        fig.suptitle(f"Samples of every mode ({view.plane_note()})")
    view.finish(fig)
    save_png(fig, path, dpi=110)
    return stats


def _with_plane(title: str, view: PathView) -> str:
    return f"{title}\n{view.plane_note()}" if view.planar else title


def plot_model(model: WritheProMP, demos, out_dir, context=None, seed: int = 0) -> dict:
    """Write the four figures of a fitted model (module docstring) to ``out_dir``.

    Parameters
    ----------
    model : WritheProMP
        Fitted; the filtration figure needs ``discovery_`` (absent after ``load``: skipped).
    demos : array_like (n_demos, n_steps, n_dofs), list of (n_steps_i, n_dofs), or Demos
        The demonstrations (any lengths), drawn in olive.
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
    demos = [as_xyz(d) for d in getattr(demos, "positions", demos)]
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
