"""``python -m executor view RUN``: the run as a Rerun recording, ``RUN/run.rrd``.

The recording (timeline ``time``, the log's ``t`` in s) holds:

- ``world/panda/<geometry>``: the Panda's link meshes from its URDF (example-robot-data's
  collision STL files, resolved from the package's share folder: Rerun reads STL, not the
  visual COLLADA files) as static ``Asset3D``, each moved by a ``Transform3D`` per shown frame
  from Pinocchio's forward kinematics of the logged joint positions (the fingers, boxes in
  the collision model, are left out);
- ``world/planned``, ``world/executed``: the TCP paths (static line strips, m), and
  ``world/tcp``, the executed TCP per shown frame;
- ``joints/<quantity>/<joint>``: joint positions (rad) with their limits, and velocity,
  acceleration and torque as ratios to their limits (1 is the limit), at every tick;
- ``tcp/<quantity>``: tracking error (mm), speed (m/s) and acceleration (m/s^2) of the TCP
  with the Cartesian limits, at every tick.

The 3-D frames are thinned to :data:`FRAME_RATE_HZ`; the time series keep every tick.
``rerun-sdk`` is an optional dependency (``pip install -e '.[viewer]'``).
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from executor.errors import ExecutorError
from executor.runlog import atomic_path
from executor.runread import RunRecord, read_run

RECORDING_FILE = "run.rrd"
FRAME_RATE_HZ = 30.0
TIMELINE = "time"
logger = logging.getLogger(__name__)


class ViewerUnavailableError(ExecutorError, ValueError):
    """``rerun-sdk`` is not installed (the ``viewer`` extra)."""


def _rerun():
    try:
        import rerun
    except ImportError as exc:
        raise ViewerUnavailableError(
            "the Rerun export needs rerun-sdk: pip install -e '.[viewer]'") from exc
    return rerun


def frame_ticks(t: np.ndarray, rate_hz: float = FRAME_RATE_HZ) -> np.ndarray:
    """Indices of the ticks shown in 3-D: the first at or after each ``1 / rate_hz`` step, and
    the last tick."""
    times = np.arange(t[0], t[-1], 1.0 / rate_hz)
    ticks = np.unique(np.append(np.searchsorted(t, times), len(t) - 1))
    return ticks[ticks < len(t)]


def write_recording(run: RunRecord, path: Path | None = None) -> Path:
    """Write the Rerun recording of ``run`` (default ``run.folder / run.rrd``), atomically.

    Raises
    ------
    ViewerUnavailableError
        If ``rerun-sdk`` is not installed.
    """
    rr = _rerun()
    path = run.folder / RECORDING_FILE if path is None else Path(path)
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream("writhe-promp", recording_id=f"{run.name}")
        rec.save(tmp)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_robot(rr, rec, run)
        _log_paths(rr, rec, run)
        _log_series(rr, rec, run)
        rec.flush()
        rec.disconnect()
    return path


def _log_robot(rr, rec, run: RunRecord) -> None:
    import pinocchio as pin

    from controllers.panda_description import panda_urdf_path

    urdf = panda_urdf_path()
    # package://example-robot-data/... resolves against the share folder holding that package.
    share = urdf.parents[4]
    model = pin.buildModelFromUrdf(str(urdf))
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                                     package_dirs=[str(share)])
    data, geometry_data = model.createData(), geometry.createData()
    log = run.log
    ticks = frame_ticks(log["t"])
    q = np.zeros((len(ticks), model.nq))
    q[:, :7] = log["q"][ticks]  # the fingers (last two) closed
    translations = np.zeros((len(geometry.geometryObjects), len(ticks), 3))
    rotations = np.zeros((len(geometry.geometryObjects), len(ticks), 3, 3))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        pin.updateGeometryPlacements(model, data, geometry, geometry_data)
        for g, placement in enumerate(geometry_data.oMg):
            translations[g, k] = placement.translation
            rotations[g, k] = placement.rotation
    times = [rr.TimeColumn(TIMELINE, duration=log["t"][ticks])]
    for g, obj in enumerate(geometry.geometryObjects):
        if not Path(obj.meshPath).is_file():  # the fingers' primitive boxes: no mesh to show
            continue
        entity = f"world/panda/{obj.name}"
        rec.log(entity, rr.Asset3D(path=obj.meshPath, albedo_factor=[0.85, 0.85, 0.88, 1.0]),
                static=True)
        rec.send_columns(entity, indexes=times, columns=rr.Transform3D.columns(
            translation=translations[g], mat3x3=rotations[g]))
    rec.send_columns("world/tcp", indexes=times, columns=rr.Points3D.columns(
        positions=log["tcp_pos"][ticks]))


def _log_paths(rr, rec, run: RunRecord) -> None:
    log = run.log
    track = log.phase_mask("track")
    rec.log("world/planned", rr.LineStrips3D([log["ref_pos"][track]], colors=[[31, 119, 180]],
                                             radii=0.002), static=True)
    rec.log("world/executed", rr.LineStrips3D([log["tcp_pos"]], colors=[[255, 127, 14]],
                                              radii=0.0015), static=True)


def _log_series(rr, rec, run: RunRecord) -> None:
    from controllers.panda import PandaModel

    limits = PandaModel().limits
    log = run.log
    times = [rr.TimeColumn(TIMELINE, duration=log["t"])]
    n = len(log)

    def series(entity: str, values: np.ndarray) -> None:
        rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(
            scalars=np.asarray(values, float)))

    for j in range(7):
        joint = f"joint_{j + 1}"
        series(f"joints/position/{joint}/q", log["q"][:, j])
        series(f"joints/position/{joint}/min", np.full(n, limits.q_min[j]))
        series(f"joints/position/{joint}/max", np.full(n, limits.q_max[j]))
        series(f"joints/velocity_ratio/{joint}", log["dq"][:, j] / limits.v_max[j])
        series(f"joints/acceleration_ratio/{joint}", log["ddq"][:, j] / limits.a_max[j])
        series(f"joints/torque_ratio/{joint}", log["tau"][:, j] / limits.tau_max[j])
    for quantity in ("velocity_ratio", "acceleration_ratio", "torque_ratio"):
        series(f"joints/{quantity}/limit", np.ones(n))
        series(f"joints/{quantity}/-limit", -np.ones(n))
    settings = run.summary.get("settings") or {}
    v_max = settings.get("cartesian_v_max") or limits.cartesian_v_max
    a_max = settings.get("cartesian_a_max") or limits.cartesian_a_max
    series("tcp/tracking_error_mm", 1e3 * log["tracking_error"])
    series("tcp/speed/executed", np.linalg.norm(log["tcp_vel"], axis=1))
    series("tcp/speed/limit", np.full(n, float(v_max)))
    series("tcp/acceleration/executed", np.linalg.norm(log["tcp_acc"], axis=1))
    series("tcp/acceleration/planned", np.linalg.norm(log["ref_acc"], axis=1))
    series("tcp/acceleration/limit", np.full(n, float(a_max)))


def has_display() -> bool:
    """Whether a viewer window can open (an X or Wayland display, or macOS/Windows)."""
    return sys.platform in ("darwin", "win32") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_viewer(path: Path) -> bool:
    """Start the Rerun viewer on ``path`` in the background; False if it cannot be."""
    viewer = shutil.which("rerun") or shutil.which("rerun", path=str(Path(sys.executable).parent))
    if viewer is None or not has_display():
        return False
    try:
        subprocess.Popen([viewer, str(path)], stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    except OSError as exc:
        logger.warning("could not start the Rerun viewer: %s", exc)
        return False
    return True


def add_view_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``view`` subcommand."""
    p = subparsers.add_parser(
        "view", help="write a run's Rerun recording (RUN/run.rrd) and open the viewer",
        description="Write RUN/run.rrd, a Rerun recording of the run (the Panda moving, planned "
                    "and executed TCP paths, joint and Cartesian time series against their "
                    "limits), and open the Rerun viewer on it when there is a display.",
    )
    p.add_argument("run", type=Path, metavar="RUN", help="run folder")
    p.add_argument("--no-open", action="store_true", help="write the recording only")
    p.set_defaults(func=run_view)
    return p


def run_view(args: argparse.Namespace) -> int:
    """Write the recording of ``args.run``; open it if there is a display."""
    path = write_recording(read_run(args.run))
    print(f"wrote {path}")
    if not args.no_open and not open_viewer(path):
        print(f"no display or viewer here: open it elsewhere with `rerun {path}`")
    return 0


__all__ = ["FRAME_RATE_HZ", "RECORDING_FILE", "ViewerUnavailableError", "add_view_parser",
           "frame_ticks", "has_display", "open_viewer", "run_view", "write_recording"]
