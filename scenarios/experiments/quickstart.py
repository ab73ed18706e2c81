"""Model-only quick look: fit a ProMP to a synthetic helix demo set and measure its writhe.

Run with ``python -m scenarios quickstart --out DIR``. It needs no robot: it fits a ProMP to
noisy helical demonstrations that curl around the z axis, computes the curvature of the mean
trajectory (Eqs. 4-7) and its writhe against the helix axis (Eqs. 8-10), and writes the report
(``report.json``) and ``quickstart.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from model.promp import ProMP
from model.writhe import gli_matrix
from scenarios.figures.canvas import save_png
from scenarios.figures.paths import PathView


def helix_demos(
    n_demos: int, rng: np.random.Generator, n_steps: int = 150
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy two-turn helices of radius 0.1 m about the z axis, shape ``(n_demos, n_steps, 3)``."""
    times = np.linspace(0.0, 4.0, n_steps)
    demos = np.empty((n_demos, n_steps, 3))
    for k in range(n_demos):
        radius = 0.1 * (1.0 + 0.1 * rng.standard_normal())
        pitch = 0.05 * (1.0 + 0.1 * rng.standard_normal())
        phase = 4.0 * np.pi * times / times[-1]
        demos[k] = np.column_stack(
            [radius * np.cos(phase), radius * np.sin(phase), pitch * phase / (2.0 * np.pi)]
        )
    demos += 5e-4 * rng.standard_normal(demos.shape)
    return times, demos


def quickstart(out: str | Path, seed: int = 0) -> dict:
    """Fit, measure, write ``out/report.json`` and ``out/quickstart.png``; return the report."""
    out = Path(out)
    rng = np.random.default_rng(seed)

    times, demos = helix_demos(20, rng)
    promp = ProMP(n_basis=20).fit(demos, times)
    mean_pos, _, mean_acc = promp.mean_trajectory(times)
    curv = promp.curvature(times)
    axis = np.array([[[0.0, 0.0, -0.5], [0.0, 0.0, 0.7]]])
    writhe = float(gli_matrix(mean_pos, axis).sum())
    report = {
        "n_demos": int(demos.shape[0]),
        "n_basis": promp.n_basis,
        "reconstruction_rms_mm": float(
            1e3 * np.sqrt(np.mean((promp.trajectory(promp.weights_, times)[0] - demos) ** 2))
        ),
        "median_radius_of_curvature_m": float(np.median(curv.radius)),
        "mean_trajectory_writhe_vs_axis": writhe,
        "expected_writhe_two_turns": 2.0,
        "mean_squared_acceleration_m2_s4": float(np.mean(np.sum(mean_acc**2, axis=-1))),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(report, indent=2))
    _plot(demos, mean_pos, curv.centers, axis[0], out / "quickstart.png")
    return report


def _plot(demos, mean_pos, centers, axis, path: Path) -> None:
    view = PathView.of([*demos, mean_pos])
    fig = Figure(figsize=(6, 5.5))
    ax = view.add_axes(fig, 1, 1, 1)
    for k, demo in enumerate(demos):
        view.plot(ax, demo, color="goldenrod", lw=0.6, alpha=0.6,
                  label=f"demonstrations ({len(demos)})" if k == 0 else None)
    view.plot(ax, mean_pos, color="k", lw=2, label="ProMP mean")
    inside = np.all((centers >= view.low) & (centers <= view.high), axis=1)
    view.scatter(ax, centers[::5][inside[::5]], s=4, color="tab:blue",
                 label="centres of curvature (Eq. 7)")
    view.helper_lines(ax, [axis], "helix axis: the writhe segment, clipped to the view",
                      color="tab:red", lw=2)
    ax.set_title("Helical demos: curvature and writhe")
    ax.legend(loc="upper left", fontsize=7)
    view.finish(fig)
    save_png(fig, path, dpi=120)
