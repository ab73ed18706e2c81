"""Model-only quick look: fit a ProMP to a synthetic helix demo set and measure its writhe.

Run with ``python -m scenarios.quickstart --out DIR``. It needs no robot: it fits a ProMP to
noisy helical demonstrations that curl around the z axis, computes the curvature of the mean
trajectory (Eqs. 4-7) and its writhe against the helix axis (Eqs. 8-10), prints a short report
and writes ``quickstart.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from model.promp import ProMP
from model.writhe import gli_matrix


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


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/quickstart"), help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random draw")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)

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
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(json.dumps(report, indent=2))
    _plot(demos, mean_pos, curv.centers, axis[0], args.out / "quickstart.png")
    for key, value in report.items():
        print(f"{key:>34}: {value:.4g}" if isinstance(value, float) else f"{key:>34}: {value}")
    print(f"outputs in {args.out}/ (report.json, quickstart.png)")
    return report


def _plot(demos, mean_pos, centers, axis, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for demo in demos:
        ax.plot(*demo.T, color="goldenrod", lw=0.6, alpha=0.6)
    ax.plot(*mean_pos.T, color="k", lw=2, label="ProMP mean")
    ax.scatter(*centers[::5].T, s=4, color="tab:blue", label="centres of curvature")
    ax.plot(*axis.T, color="tab:red", lw=2, label="writhe segment")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
