"""PNG plots of a run: planned vs executed path, tracking error, accelerations and torques.

Figures are built with matplotlib's object-oriented API on the Agg canvas (no pyplot state, no
display needed) and written atomically like every other run file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from controllers.panda_description import PandaLimits
from executor.runlog import PHASES, RunLog, atomic_path

PLOT_FILES = ("path3d.png", "tracking_error.png", "acceleration.png")
# Shaded backgrounds: settle and finish grey, braking (stop) red.
_PHASE_COLOURS = {"settle": "0.92", "finish": "0.92", "stop": "#f6d5d5"}
_PHASE_LABELS = {"settle": "settle / finish phase (holding still)",
                 "finish": "settle / finish phase (holding still)",
                 "stop": "braking to rest after a fault"}


def write_plots(out: Path, log: RunLog, summary: dict, limits: PandaLimits) -> list[Path]:
    """Write the three figures of :data:`PLOT_FILES` into ``out``.

    Parameters
    ----------
    out : pathlib.Path
        Run folder.
    log : RunLog
        The run's arrays.
    summary : dict
        Its status and headline metrics go into the titles.
    limits : controllers.panda.PandaLimits
        Joint acceleration and torque limits the ratios are taken against.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    title = (f"status {summary.get('status')}, time scaling "
             f"{summary.get('time_scaling', 1.0):.3g}")
    figures = (_path_figure(log, title), _error_figure(log, summary),
               _acceleration_figure(log, title, limits))
    paths = []
    for name, fig in zip(PLOT_FILES, figures, strict=True):
        path = out / name
        with atomic_path(path) as tmp:
            FigureCanvasAgg(fig)
            fig.savefig(tmp, format="png")
        paths.append(path)
    return paths


def _path_figure(log: RunLog, title: str) -> Figure:
    fig = Figure(figsize=(6.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    track = log.phase_mask("track")
    ax.plot(*log["ref_pos"][track].T, color="tab:blue", lw=1.5, label="planned (time-scaled)")
    ax.plot(*log["tcp_pos"].T, color="tab:orange", lw=1.0, ls="--", label="executed")
    stop = log.phase_mask("stop")
    if stop.any():
        ax.plot(*log["tcp_pos"][stop].T, color="tab:red", lw=2.0, label="braking (fault)")
    _equal_scales(ax, log["tcp_pos"], log["ref_pos"][track])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"TCP path: {title}")
    ax.legend(loc="upper left", fontsize=8)
    return fig


def _equal_scales(ax, *paths: np.ndarray) -> None:
    """One scale on x, y and z: a cube about the paths' box (a flat path is shown flat)."""
    points = np.concatenate([p.reshape(-1, 3) for p in paths])
    low, high = points.min(axis=0), points.max(axis=0)
    centre, half = 0.5 * (low + high), 0.55 * max(float(np.max(high - low)), 1e-6)
    ax.set(xlim=centre[0] + [-half, half], ylim=centre[1] + [-half, half],
           zlim=centre[2] + [-half, half])
    ax.set_box_aspect((1.0, 1.0, 1.0))


def _error_figure(log: RunLog, summary: dict) -> Figure:
    fig = Figure(figsize=(8, 4))
    ax = fig.add_subplot()
    t = log["t"]
    _shade_phases(ax, log)
    ax.plot(t, 1e3 * log["tracking_error"], color="tab:orange", lw=1.0,
            label="executed - planned")
    ax.plot(t, 1e3 * np.linalg.norm(log["shaped_pos"] - log["ref_pos"], axis=1),
            color="tab:blue", lw=1.0, ls=":", label="shaped - planned")
    ax.plot(t, 1e3 * np.linalg.norm(log["tcp_pos"] - log["shaped_pos"], axis=1),
            color="tab:green", lw=0.8, label="executed - shaped")
    tolerance = (summary.get("deviation") or {}).get("tolerance_mm")
    if tolerance is not None and tolerance <= 3 * max(1e3 * float(log["tracking_error"].max()),
                                                      1e-9):
        ax.axhline(tolerance, color="k", lw=0.6, ls="--",
                   label=f"deviation tolerance ({tolerance:.3g} mm)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("TCP position error (mm)")
    rms = summary.get("tracking_rms_mm")
    ax.set_title("tracking error" + ("" if rms is None else f": RMS {rms:.3g} mm, max "
                                     f"{summary.get('tracking_max_mm'):.3g} mm"))
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def _acceleration_figure(log: RunLog, title: str, limits: PandaLimits) -> Figure:
    fig = Figure(figsize=(8, 6.5))
    top, bottom = fig.subplots(2, 1, sharex=True)
    t = log["t"]
    _shade_phases(top, log)
    top.plot(t, np.linalg.norm(log["ref_acc"], axis=1), color="tab:blue", lw=1.2,
             label="planned")
    top.plot(t, np.linalg.norm(log["shaped_acc"], axis=1), color="tab:purple", lw=0.8,
             ls=":", label="shaped")
    top.plot(t, np.linalg.norm(log["tcp_acc"], axis=1), color="tab:orange", lw=0.8,
             label="executed")
    top.set_ylabel("|TCP acceleration| (m/s²)")
    top.set_title(f"accelerations: {title}")
    top.legend(fontsize=8, loc="best")
    _shade_phases(bottom, log)
    # Ratios to the limits make the seven joints comparable on one axis.
    bottom.plot(t, (np.abs(log["ddq"]) / limits.a_max).max(axis=1), color="tab:red", lw=0.8,
                label="joint acceleration / limit (worst joint)")
    bottom.plot(t, (np.abs(log["tau"]) / limits.tau_max).max(axis=1), color="tab:gray",
                lw=0.8, label="torque / limit (worst joint)")
    bottom.axhline(1.0, color="k", lw=0.6, ls="--", label="the limit")
    bottom.set_xlabel("t (s)")
    bottom.set_ylabel("|value| / limit (ratio)")
    bottom.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def _shade_phases(ax, log: RunLog) -> None:
    """Shade the phases other than tracking, each colour named once in the legend."""
    t, phase = log["t"], log["phase"]
    named = set()
    for name, colour in _PHASE_COLOURS.items():
        mask = phase == PHASES.index(name)
        if mask.any():
            label = None if _PHASE_LABELS[name] in named else _PHASE_LABELS[name]
            named.add(_PHASE_LABELS[name])
            ax.axvspan(t[mask].min(), t[mask].max(), color=colour, lw=0, zorder=0, label=label)
