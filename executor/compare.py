"""``python -m executor compare RUN RUN [...] [--out DIR]``: runs side by side.

:func:`comparison_table` puts the headline figures of each run's ``summary.json`` in columns,
with their units; :func:`write_comparison_plots` overlays the runs' TCP paths, tracking errors
and accelerations against the limits (one colour per run, named by its folder in the legends).
Runs are read with :func:`executor.runread.read_run`, so a folder that is not a complete run is
bad input (exit status 2) before anything is printed or written.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from executor.runlog import atomic_path
from executor.runread import RunReadError, RunRecord, read_run

COMPARE_FILES = ("compare_paths.png", "compare_tracking_error.png", "compare_acceleration.png")
#: The rows of the table: (summary key, label, unit) ("1" for ratios and factors).
ROWS = (
    ("status", "status", ""),
    ("tracking_rms_mm", "tracking RMS", "mm"),
    ("tracking_max_mm", "tracking max", "mm"),
    ("planned_msa", "planned MSA", "m^2/s^4"),
    ("executed_msa", "executed MSA", "m^2/s^4"),
    ("joint_vel_peak_ratio", "joint velocity peak / limit", "1"),
    ("joint_acc_peak_ratio", "joint acceleration peak / limit", "1"),
    ("joint_jerk_peak_ratio", "joint jerk peak / limit", "1"),
    ("torque_peak_ratio", "torque peak / limit", "1"),
    ("time_scaling", "time scaling", "1"),
    ("real_time_factor", "real-time factor", "1"),
    ("n_limit_violations", "limit violations", "ticks"),
)
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
            "tab:pink", "tab:gray", "tab:olive", "tab:cyan")


def read_runs(folders: Sequence[str | Path]) -> list[RunRecord]:
    """Read two or more complete runs; legends and columns name each by its folder.

    Raises
    ------
    RunReadError
        If fewer than two folders are given or one is not a complete run.
    """
    if len(folders) < 2:
        raise RunReadError("compare needs at least two run folders (one run's own figures are "
                           "in its folder)")
    runs = [read_run(folder) for folder in folders]
    names = [run.name for run in runs]
    if len(set(names)) < len(names):  # same folder names in different places: use the paths
        runs = [RunRecord(r.folder, str(r.folder), r.summary, r.log) for r in runs]
    return runs


def comparison_table(runs: Sequence[RunRecord]) -> str:
    """The :data:`ROWS` of every run as a plain-text table (one column per run)."""
    header = ["", "unit", *(run.name for run in runs)]
    body = [[label, unit, *(_cell(run.summary.get(key)) for run in runs)]
            for key, label, unit in ROWS]
    widths = [max(len(row[j]) for row in [header, *body]) for j in range(len(header))]
    lines = ["  ".join(cell.ljust(w) if j < 2 else cell.rjust(w)
                       for j, (cell, w) in enumerate(zip(row, widths, strict=True))).rstrip()
             for row in [header, *body]]
    return "\n".join(lines)


def _cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def write_comparison_plots(out: Path, runs: Sequence[RunRecord]) -> list[Path]:
    """Write the figures of :data:`COMPARE_FILES` into ``out`` (created); the files written."""
    from controllers.panda import PandaModel  # Pinocchio only when figures are asked for

    limits = PandaModel().limits
    out.mkdir(parents=True, exist_ok=True)
    figures = (_paths_figure(runs), _error_figure(runs), _acceleration_figure(runs, limits))
    paths = []
    for name, fig in zip(COMPARE_FILES, figures, strict=True):
        path = out / name
        with atomic_path(path) as tmp:
            FigureCanvasAgg(fig)
            fig.savefig(tmp, format="png")
        paths.append(path)
    return paths


def _colour(k: int) -> str:
    return _COLOURS[k % len(_COLOURS)]


def _paths_figure(runs: Sequence[RunRecord]) -> Figure:
    fig = Figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    drawn = []
    for k, run in enumerate(runs):
        track = run.log.phase_mask("track")
        planned, executed = run.log["ref_pos"][track], run.log["tcp_pos"]
        ax.plot(*planned.T, color=_colour(k), lw=1.5, label=f"{run.name}: planned")
        ax.plot(*executed.T, color=_colour(k), lw=1.0, ls="--", label=f"{run.name}: executed")
        drawn += [planned, executed]
    points = np.concatenate(drawn)
    low, high = points.min(axis=0), points.max(axis=0)
    centre, half = 0.5 * (low + high), 0.55 * max(float(np.max(high - low)), 1e-6)
    ax.set(xlim=centre[0] + [-half, half], ylim=centre[1] + [-half, half],
           zlim=centre[2] + [-half, half])
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("TCP paths: planned (solid) and executed (dashed)")
    ax.legend(loc="upper left", fontsize=7)
    return fig


def _error_figure(runs: Sequence[RunRecord]) -> Figure:
    fig = Figure(figsize=(8, 4))
    ax = fig.add_subplot()
    for k, run in enumerate(runs):
        rms = run.summary.get("tracking_rms_mm")
        note = "" if rms is None else f" (RMS {rms:.3g} mm)"
        ax.plot(run.log["t"], 1e3 * run.log["tracking_error"], color=_colour(k), lw=1.0,
                label=f"{run.name}{note}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|executed - planned| TCP (mm)")
    ax.set_title("tracking error")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def _acceleration_figure(runs: Sequence[RunRecord], limits) -> Figure:
    fig = Figure(figsize=(8, 6.5))
    top, bottom = fig.subplots(2, 1, sharex=True)
    a_max = set()
    for k, run in enumerate(runs):
        log = run.log
        top.plot(log["t"], np.linalg.norm(log["tcp_acc"], axis=1), color=_colour(k), lw=0.8,
                 label=run.name)
        bottom.plot(log["t"], (np.abs(log["ddq"]) / limits.a_max).max(axis=1),
                    color=_colour(k), lw=0.8, label=run.name)
        own = (run.summary.get("settings") or {}).get("cartesian_a_max")
        a_max.add(float(limits.cartesian_a_max if own is None else own))
    for value in sorted(a_max):
        top.axhline(value, color="k", lw=0.6, ls="--",
                    label=f"Cartesian acceleration limit ({value:.3g} m/s²)")
    top.set_ylabel("|executed TCP acceleration| (m/s²)")
    top.set_title("accelerations against the limits")
    top.legend(fontsize=8, loc="best")
    bottom.axhline(1.0, color="k", lw=0.6, ls="--", label="the limit")
    bottom.set_xlabel("t (s)")
    bottom.set_ylabel("joint acceleration / limit, worst joint (1)")
    bottom.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def add_compare_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``compare`` subcommand."""
    p = subparsers.add_parser(
        "compare", help="compare two or more run folders: a table and overlay figures",
        description="Print the headline figures of two or more run folders side by side "
                    "(status, tracking error, MSA, peak/limit ratios, time scaling, real-time "
                    "factor, limit violations) and, with --out, write overlay figures "
                    f"({', '.join(COMPARE_FILES)}).",
    )
    p.add_argument("runs", type=Path, nargs="+", metavar="RUN", help="run folders")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder to write the overlay figures into")
    p.set_defaults(func=run_compare)
    return p


def run_compare(args: argparse.Namespace) -> int:
    """Print the table of ``args.runs``; write the figures into ``args.out`` if given."""
    runs = read_runs(args.runs)
    print(comparison_table(runs))
    if args.out is not None:
        if args.out.exists() and not args.out.is_dir():
            raise RunReadError(f"--out {args.out}: not a folder")
        for path in write_comparison_plots(args.out, runs):
            print(f"wrote {path}")
    return 0


__all__ = ["COMPARE_FILES", "ROWS", "add_compare_parser", "comparison_table", "read_runs",
           "run_compare", "write_comparison_plots"]
