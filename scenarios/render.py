"""Headless rendering of an executed run: a GIF replaying the logged joint trajectory.

The run folder's ``log.parquet`` gives the measured joint positions ``q`` at every control tick;
:func:`render_run` replays them at a few frames per second on a Panda loaded with its visual
meshes in a private PyBullet client (DIRECT mode) and draws each frame with PyBullet's software
TinyRenderer, so no display or GPU is needed. The planned path (``plan.csv``) is shown as small
green spheres, which the renderer hides correctly behind the arm (PyBullet's debug lines are
not rendered by TinyRenderer); the executed TCP path so far is drawn over the image in red with
Pillow, with the time and phase. Pillow writes the GIF.

``python -m scenarios.render RUN_DIR`` writes ``RUN_DIR/run.gif``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
import pybullet as pb
from PIL import Image, ImageDraw

from controllers.panda import ARM_JOINT_NAMES, panda_urdf_path
from executor.errors import ExecutorError
from executor.plan import load_plan
from executor.sim import SceneBox
from scenarios.batch import scene_boxes
from scenarios.errors import ScenarioInputError

PLAN_RGBA = (0.1, 0.7, 0.2, 1.0)
TRAIL_RGB = (220, 30, 30)
FLOOR_RGBA = (0.86, 0.88, 0.92, 1.0)
_N_MARKERS = 60  # spheres along the planned path
_MARKER_RADIUS = 0.007  # m
_MAX_SIZE = 4096  # pixels, per side


@dataclass(frozen=True)
class Camera:
    """A camera orbiting a target point, as PyBullet's ``computeViewMatrixFromYawPitchRoll``.

    Attributes
    ----------
    target : tuple of float or None
        Point looked at (m, base frame); None frames the run (between the robot's base and the
        planned path).
    distance : float
        Distance from the target (m).
    yaw_deg, pitch_deg : float
        Orbit angles (deg) about the vertical and the horizontal axis (negative looks down).
    fov_deg : float
        Vertical field of view (deg).
    near, far : float
        Clipping distances (m).
    """

    target: tuple[float, float, float] | None = None
    distance: float = 1.4
    yaw_deg: float = 50.0
    pitch_deg: float = -20.0
    fov_deg: float = 45.0
    near: float = 0.05
    far: float = 6.0

    def view_matrix(self) -> list[float]:
        """The 4x4 view matrix, column-major (PyBullet's layout)."""
        if self.target is None:
            raise ScenarioInputError("Camera.target is None: set it or let render_run frame "
                                     "the run")
        return list(pb.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=list(self.target), distance=self.distance, yaw=self.yaw_deg,
            pitch=self.pitch_deg, roll=0.0, upAxisIndex=2))

    def projection_matrix(self, width: int, height: int) -> list[float]:
        """The 4x4 perspective projection for a ``width`` x ``height`` image, column-major."""
        return list(pb.computeProjectionMatrixFOV(fov=self.fov_deg, aspect=width / height,
                                                  nearVal=self.near, farVal=self.far))

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """Pixel coordinates of 3-D points in the rendered image.

        Parameters
        ----------
        points : numpy.ndarray, shape (n, 3)
            Points in the base frame (m).
        width, height : int
            Image size (pixels).

        Returns
        -------
        numpy.ndarray, shape (n, 2)
            ``(column, row)`` in pixel indices from the top-left corner, fractional: the point
            falls in the pixel ``(round(row), round(column))`` of the image (Pillow's drawing
            coordinates too). Only meaningful for points in front of the camera.
        """
        view = np.reshape(self.view_matrix(), (4, 4), order="F")
        proj = np.reshape(self.projection_matrix(width, height), (4, 4), order="F")
        homogeneous = np.column_stack([points, np.ones(len(points))])
        clip = homogeneous @ (proj @ view).T
        ndc = clip[:, :2] / clip[:, 3:4]
        # TinyRenderer puts pixel centres at integer window coordinates and flips rows as
        # ``height - 1 - y`` (measured against its segmentation mask, see the tests).
        return np.column_stack([(ndc[:, 0] + 1.0) * 0.5 * width,
                                (1.0 - ndc[:, 1]) * 0.5 * height - 1.0])


@dataclass(frozen=True)
class RunReplay:
    """What a run folder holds for a replay.

    Attributes
    ----------
    t : numpy.ndarray, shape (n_ticks,)
        Tick times (s; negative while settling).
    phase : numpy.ndarray of str, shape (n_ticks,)
        "settle", "track", "finish" or "stop".
    q : numpy.ndarray, shape (n_ticks, 7)
        Measured joint positions (rad).
    tcp : numpy.ndarray, shape (n_ticks, 3)
        Executed TCP positions (m).
    plan : numpy.ndarray, shape (n_points, 3)
        Planned TCP positions (m).
    scene : tuple of SceneBox
        Static boxes of the run.
    status : str
        The run's status from ``summary.json`` ("ok", a fault, or "unknown").
    """

    t: np.ndarray
    phase: np.ndarray
    q: np.ndarray
    tcp: np.ndarray
    plan: np.ndarray
    scene: tuple[SceneBox, ...]
    status: str


def load_replay(run_dir: str | Path, scene: Sequence[Mapping | SceneBox] | None = None
                ) -> RunReplay:
    """Read a run folder written by :func:`executor.loop.execute`.

    Parameters
    ----------
    run_dir : path-like
        Folder with ``log.parquet`` (and ``plan.csv``, ``summary.json`` if present).
    scene : sequence of dict or SceneBox, optional
        Boxes to show (see :func:`scenarios.batch.scene_boxes`: a scenario's ``scene()`` boxes
        work); default those recorded in ``summary.json``'s settings, if any.

    Returns
    -------
    RunReplay

    Raises
    ------
    ScenarioInputError
        If the folder or its log is missing, unreadable or empty.
    """
    run = Path(run_dir)
    log_path = run / "log.parquet"
    if not log_path.is_file():
        raise ScenarioInputError(f"{run}: no log.parquet; pass a run folder written by "
                                 "execute(..., out_dir=...) or python -m executor track")
    columns = ["t", "phase", *(f"q_{j}" for j in range(1, 8)),
               *(f"tcp_pos_{a}" for a in "xyz"), *(f"ref_pos_{a}" for a in "xyz")]
    try:
        frame = pd.read_parquet(log_path, columns=columns)
    except Exception as exc:  # pyarrow's errors for a truncated file or missing columns
        raise ScenarioInputError(f"{log_path}: not a readable run log ({exc})") from exc
    if len(frame) == 0:
        raise ScenarioInputError(f"{log_path}: the run has no ticks to replay")
    summary = _read_json(run / "summary.json")
    if scene is None:
        scene = summary.get("settings", {}).get("scene", [])
    try:
        boxes = scene_boxes(scene)
    except ScenarioInputError as exc:
        raise ScenarioInputError(f"{run}: bad scene: {exc}") from exc
    plan_path = run / "plan.csv"
    if plan_path.is_file():
        plan = load_plan(plan_path).position
    else:
        plan = frame[[f"ref_pos_{a}" for a in "xyz"]].to_numpy(float)
    return RunReplay(
        t=frame["t"].to_numpy(float),
        phase=frame["phase"].astype(str).to_numpy(),
        q=frame[[f"q_{j}" for j in range(1, 8)]].to_numpy(float),
        tcp=frame[[f"tcp_pos_{a}" for a in "xyz"]].to_numpy(float),
        plan=plan,
        scene=boxes,
        status=str(summary.get("status", "unknown")),
    )


def frame_ticks(t: np.ndarray, fps: float, speed: float = 1.0) -> np.ndarray:
    """Tick indices shown at ``fps`` frames per second, playing ``speed`` x real time.

    Frame ``k`` shows the last tick at or before ``t[0] + k speed / fps``; the last tick is
    always shown.

    Returns
    -------
    numpy.ndarray of int, shape (n_frames,)
    """
    step = speed / fps
    times = t[0] + step * np.arange(int(np.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
    ticks = np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)
    if ticks[-1] != len(t) - 1:
        ticks = np.append(ticks, len(t) - 1)
    return ticks


def render_frames(replay: RunReplay, ticks: np.ndarray, width: int = 320, height: int = 240,
                  camera: Camera | None = None) -> list[np.ndarray]:
    """Render the arm at the given ticks of a replay.

    Parameters
    ----------
    replay : RunReplay
    ticks : numpy.ndarray of int, shape (n_frames,)
        Indices into the replay's arrays.
    width, height : int
        Image size (pixels).
    camera : Camera, optional
        Default: :class:`Camera` framing the run.

    Returns
    -------
    list of numpy.ndarray, each shape (height, width, 3), uint8
        RGB frames with the executed TCP path and the time drawn over them.
    """
    camera = framed_camera(replay, camera)
    view, proj = camera.view_matrix(), camera.projection_matrix(width, height)
    trail = camera.project(replay.tcp, width, height)
    frames = []
    with _Stage(replay) as stage:
        for k in ticks:
            stage.pose(replay.q[k])
            rgb = stage.image(width, height, view, proj)
            image = Image.fromarray(rgb)
            draw = ImageDraw.Draw(image)
            if k > 0:
                draw.line([tuple(p) for p in trail[: k + 1]], fill=TRAIL_RGB, width=2)
            draw.text((4, 4), f"t = {replay.t[k]:6.2f} s  {replay.phase[k]}", fill=(0, 0, 0))
            frames.append(np.asarray(image))
    return frames


def framed_camera(replay: RunReplay, camera: Camera | None = None) -> Camera:
    """``camera`` (default :class:`Camera`) aimed between the robot's base and the plan."""
    camera = Camera() if camera is None else camera
    if camera.target is not None:
        return camera
    lo, hi = replay.plan.min(axis=0), replay.plan.max(axis=0)
    # Halfway between the arm's shoulder and the middle of the path: both stay in view.
    target = 0.5 * (np.array([0.0, 0.0, 0.35]) + 0.5 * (lo + hi))
    return replace(camera, target=tuple(float(x) for x in target))


def render_run(run_dir: str | Path, out: str | Path = "run.gif", fps: float = 10,
               width: int = 320, height: int = 240, *, speed: float = 1.0,
               camera: Camera | None = None,
               scene: Sequence[Mapping | SceneBox] | None = None) -> Path:
    """Replay a run folder's joint trajectory as a GIF.

    Parameters
    ----------
    run_dir : path-like
        Run folder (``log.parquet``, ``plan.csv``, ``summary.json``).
    out : path-like
        GIF file; a relative path is taken inside ``run_dir``.
    fps : float
        Frames per second of the GIF, in (0, 100].
    width, height : int
        Image size (pixels).
    speed : float
        Playback speed relative to real time (2: twice as fast), > 0.
    camera : Camera, optional
        Default: :class:`Camera` framing the run.
    scene : sequence of dict or SceneBox, optional
        Boxes to show; default those recorded in the run's ``summary.json``.

    Returns
    -------
    pathlib.Path
        The GIF written.

    Raises
    ------
    ScenarioInputError
        On a missing or unreadable run folder, or ``fps``, ``speed``, ``width`` or ``height``
        out of range.
    """
    if not (isinstance(fps, int | float) and 0 < fps <= 100):
        raise ScenarioInputError(f"fps must be a number in (0, 100], got {fps!r}")
    if not (isinstance(speed, int | float) and np.isfinite(speed) and speed > 0):
        raise ScenarioInputError(f"speed must be a finite number > 0, got {speed!r}")
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or not (
                16 <= value <= _MAX_SIZE):
            raise ScenarioInputError(f"{name} must be an integer in [16, {_MAX_SIZE}] pixels, "
                                     f"got {value!r}")
    replay = load_replay(run_dir, scene)
    frames = render_frames(replay, frame_ticks(replay.t, fps, speed), width, height, camera)
    path = Path(out)
    if not path.is_absolute():
        path = Path(run_dir) / path
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    # GIF delays are whole hundredths of a second in the file; Pillow rounds the milliseconds.
    images[0].save(path, save_all=True, append_images=images[1:], duration=1000.0 / fps,
                   loop=0)
    return path


class _Stage:
    """A private DIRECT PyBullet client holding the arm (with visual meshes), floor, boxes and
    the planned path's markers."""

    def __init__(self, replay: RunReplay) -> None:
        self.cid = pb.connect(pb.DIRECT)
        try:
            self._build(replay)
        except BaseException:
            self.close()
            raise

    def _build(self, replay: RunReplay) -> None:
        cid = self.cid
        self.body = pb.loadURDF(str(panda_urdf_path()), useFixedBase=True, physicsClientId=cid)
        names = {pb.getJointInfo(self.body, j, physicsClientId=cid)[1].decode(): j
                 for j in range(pb.getNumJoints(self.body, physicsClientId=cid))}
        self.joints = [names[n] for n in ARM_JOINT_NAMES]
        floor = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[1.5, 1.5, 0.005],
                                     rgbaColor=FLOOR_RGBA, physicsClientId=cid)
        pb.createMultiBody(baseVisualShapeIndex=floor, basePosition=[0.0, 0.0, -0.005],
                           physicsClientId=cid)
        for box in replay.scene:
            shape = pb.createVisualShape(pb.GEOM_BOX, halfExtents=box.half_extents,
                                         rgbaColor=box.rgba, physicsClientId=cid)
            pb.createMultiBody(baseVisualShapeIndex=shape, basePosition=box.position,
                               physicsClientId=cid)
        marker = pb.createVisualShape(pb.GEOM_SPHERE, radius=_MARKER_RADIUS,
                                      rgbaColor=PLAN_RGBA, physicsClientId=cid)
        pb.createMultiBody(baseVisualShapeIndex=marker,
                           batchPositions=path_markers(replay.plan, _N_MARKERS).tolist(),
                           physicsClientId=cid)

    def pose(self, q: np.ndarray) -> None:
        for j, qj in zip(self.joints, q, strict=True):
            pb.resetJointState(self.body, j, float(qj), physicsClientId=self.cid)

    def image(self, width: int, height: int, view: list[float], proj: list[float]
              ) -> np.ndarray:
        _, _, rgba, _, _ = pb.getCameraImage(width, height, view, proj,
                                             renderer=pb.ER_TINY_RENDERER,
                                             flags=pb.ER_NO_SEGMENTATION_MASK,
                                             physicsClientId=self.cid)
        return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3].copy()

    def close(self) -> None:
        if self.cid >= 0:
            pb.disconnect(physicsClientId=self.cid)
            self.cid = -1

    def __enter__(self) -> _Stage:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def path_markers(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced in arc length along a polyline, shape ``(n, 3)`` (m).

    A path that does not move gives ``n`` copies of its first point.
    """
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    s = np.linspace(0.0, arc[-1], n)
    return np.column_stack([np.interp(s, arc, path[:, a]) for a in range(3)])


def _read_json(path: Path) -> dict:
    if not path.is_file():
        return {}
    try:
        content = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return content if isinstance(content, dict) else {}


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m scenarios.render`` parser."""
    defaults = Camera()
    p = argparse.ArgumentParser(
        prog="python -m scenarios.render",
        description="Replay a run folder's joint trajectory headless (PyBullet TinyRenderer) "
                    "and write a GIF with the planned (green) and executed (red) TCP paths.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="run folder (log.parquet)")
    p.add_argument("--out", type=Path, default=Path("run.gif"),
                   help="GIF file (relative: inside RUN_DIR)")
    p.add_argument("--fps", type=float, default=10.0, help="frames per second")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed / real time")
    p.add_argument("--width", type=int, default=320, help="pixels")
    p.add_argument("--height", type=int, default=240, help="pixels")
    p.add_argument("--distance", type=float, default=defaults.distance, help="camera (m)")
    p.add_argument("--yaw", type=float, default=defaults.yaw_deg, help="camera yaw (deg)")
    p.add_argument("--pitch", type=float, default=defaults.pitch_deg, help="camera pitch (deg)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the render CLI; returns the exit status (0 written, 2 bad input)."""
    args = build_parser().parse_args(argv)
    camera = Camera(distance=args.distance, yaw_deg=args.yaw, pitch_deg=args.pitch)
    try:
        path = render_run(args.run_dir, args.out, args.fps, args.width, args.height,
                          speed=args.speed, camera=camera)
    except (ScenarioInputError, ExecutorError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with Image.open(path) as gif:
        print(f"{path}: {gif.n_frames} frames, {gif.size[0]}x{gif.size[1]} pixels")
    return 0


if __name__ == "__main__":
    sys.exit(main())
