"""Figures of a fitted writhe ProMP, and a small synthetic demonstration set to try it on.

``plot_model(model, demos, out_dir)`` writes five PNGs (Agg backend):

- ``demos.png``: the demos with the ProMP mean and, with contexts, the decontextualized demos
  nu_k of Eqs. (13)-(16) around Y* (Sect. 3.1);
- ``radius_filtration.png``: R(t) of Y* with the filtration levels, the mean + std threshold,
  the candidates (size ~ persistence) and the chosen cuts (Sect. 3.2, Figs. 4-5);
- ``segments.png``: the demos, Y* and the writhe segments in 3-D (Fig. 9);
- ``perturbations.png``: step changes of the strongest writhe component of each segment
  (Figs. 12-13);
- ``samples.png``: samples of every mode against the data, with their MSA and diversity
  (Figs. 14-15, Sect. 4).

CLI: ``python -m scenarios.plot_model [--scenario NAME] --out DIR`` fits the model on a
scenario's demonstrations (default: :func:`two_curl_demos`, with contexts) and prints the written
paths as JSON.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from model.gaussian import decontextualize  # noqa: E402
from model.metrics import diversity, mean_squared_acceleration  # noqa: E402
from model.writhe_promp import WritheProMP  # noqa: E402

__all__ = ["two_curl_demos", "plot_model", "main"]

logger = logging.getLogger(__name__)


def two_curl_demos(
    n_demos: int = 40,
    n_steps: int = 200,
    rng: np.random.Generator | None = None,
    noise: float = 5e-4,
    variation: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Demos that curl about z, run straight, then curl about a horizontal axis.

    Each demo: an arc of radius r_a (m) through angle theta_a about the z-axis (with a small
    pitch), a straight stretch of length L, then an arc of radius r_b through theta_b in the
    vertical plane of the stretch. r_a, r_b ~ 0.15 exp(variation N), theta ~ pi (1.4 +
    variation N), L ~ 0.08 exp(2 variation N); samples uniform in arc length, plus white
    noise of ``noise`` m.

    Returns
    -------
    demos : ndarray, shape (n_demos, n_steps, 3)
        Positions (m), one per demo, time uniform over [0, 1] s.
    contexts : ndarray, shape (n_demos, 3)
        End point of each demo (m), a natural context (where the motion must arrive).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    z = np.array([0.0, 0.0, 1.0])
    out = np.empty((n_demos, n_steps, 3))
    for k in range(n_demos):
        ra, rb = 0.15 * np.exp(variation * rng.standard_normal(2))
        ta, tb = np.pi * (1.4 + variation * rng.standard_normal(2))
        length = 0.08 * np.exp(2 * variation * rng.standard_normal())
        pitch = 0.004 * rng.standard_normal()
        s = np.linspace(0.0, ra * ta + length + rb * tb, n_steps)
        a, b = s <= ra * ta, s > ra * ta + length
        ph = s[a] / ra
        p = np.empty((n_steps, 3))
        p[a] = np.c_[ra * np.sin(ph), ra * (1 - np.cos(ph)), pitch * ph]
        end_a = np.array([ra * np.sin(ta), ra * (1 - np.cos(ta)), pitch * ta])
        tangent = np.array([np.cos(ta), np.sin(ta), 0.0])
        mid = ~a & ~b
        p[mid] = end_a + np.outer(s[mid] - ra * ta, tangent)
        ph = (s[b] - ra * ta - length) / rb
        start_b = end_a + length * tangent
        p[b] = start_b + np.outer(rb * np.sin(ph), tangent) + np.outer(rb * (1 - np.cos(ph)), z)
        out[k] = p + noise * rng.standard_normal(p.shape)
    return out, out[:, -1].copy()


def _xyz(p: np.ndarray) -> np.ndarray:
    return p if p.shape[-1] == 3 else np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], -1)


def _demos_plot(model: WritheProMP, demos: list[np.ndarray], path: Path) -> None:
    panels = 1 if model.contexts_ is None else 2
    fig = plt.figure(figsize=(6 * panels, 5))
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
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _radius_plot(model: WritheProMP, path: Path) -> None:
    disc = model.discovery_
    filt = disc.filtration
    fig, ax = plt.subplots(figsize=(8, 4))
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
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _segments_plot(model: WritheProMP, demos: list[np.ndarray], path: Path) -> None:
    fig = plt.figure(figsize=(7, 6))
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
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _perturbation_plot(model: WritheProMP, context, path: Path) -> None:
    n_seg = len(model.segments_)
    sd = model.chunk_writhe_.std(axis=0).reshape(-1, n_seg)
    fig = plt.figure(figsize=(6 * n_seg, 5))
    for j in range(n_seg):
        chunk = int(np.argmax(sd[:, j]))
        deltas = np.linspace(-2, 2, 5) * sd[chunk, j]
        res = model.perturb((chunk, j), deltas, context=context)
        ax = fig.add_subplot(1, n_seg, j + 1, projection="3d")
        for d, p in zip(deltas, _xyz(res.positions), strict=True):
            ax.plot(*p.T, color=plt.cm.coolwarm(0.5 + d / (4 * sd[chunk, j] + 1e-300)))
        ax.plot(*model.segments_[j].T, "k-", lw=3)
        ax.set_title(f"chunk {chunk} vs segment {j}: delta in +-2 sd")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _samples_plot(model: WritheProMP, demos: list[np.ndarray], context, path: Path,
                  seed: int) -> dict:
    modes = [("baseline", 1.0), ("writhe", 1.0), ("writhe-mean", 1.0), ("tempered", 0.5)]
    fig = plt.figure(figsize=(5 * len(modes), 5))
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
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


def main(argv: list[str] | None = None) -> dict:
    """CLI: fit on :func:`two_curl_demos` and plot; prints and returns the result as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=None,
                        help="a registered scenario (default: the two-curl synthetic set)")
    parser.add_argument("--out", default="runs/plot_model", help="output folder")
    parser.add_argument("--n-demos", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    if args.scenario is None:
        demos, contexts = two_curl_demos(args.n_demos or 40, rng=rng)
        model = WritheProMP(random_state=rng).fit(demos, contexts)
    else:
        from scenarios.registry import get_scenario
        from scenarios.run import fit_scenario_model

        model, demos = fit_scenario_model(get_scenario(args.scenario), rng, args.n_demos)
    result = plot_model(model, demos, args.out, seed=args.seed)
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
