"""Headless rendering of an executed run: a GIF replaying the logged joint trajectory.

The run folder's ``log.parquet`` gives the measured joint positions ``q`` at every control tick;
:func:`render_run` replays them at a few frames per second on a Panda loaded with its visual
meshes in a private PyBullet client (DIRECT mode) and draws each frame with PyBullet's software
TinyRenderer, so no display or GPU is needed. The planned path (``plan.csv``) is shown as small
green spheres, which the renderer hides correctly behind the arm (PyBullet's debug lines are
not rendered by TinyRenderer); the executed TCP path so far is drawn over the image in red with
Pillow, with the time and phase. Pillow writes the GIF.

``python -m scenarios.render RUN_DIR`` writes ``RUN_DIR/run.gif``.

The camera is in :mod:`scenarios.camera`, the reading of the run folder in
:mod:`scenarios.replay` and the PyBullet scene in :mod:`scenarios.render_stage`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from executor.errors import ExecutorError
from executor.sim import SceneBox
from scenarios.camera import Camera
from scenarios.errors import ScenarioInputError
from scenarios.render_stage import FLOOR_RGBA, PLAN_RGBA, Stage, path_markers
from scenarios.replay import RunReplay, frame_ticks, load_replay

# Public names, with those of the split-off modules that callers import from here.
__all__ = ["FLOOR_RGBA", "PLAN_RGBA", "TRAIL_RGB", "Camera", "RunReplay", "build_parser",
           "frame_ticks", "framed_camera", "load_replay", "main", "path_markers",
           "render_frames", "render_run"]

TRAIL_RGB = (220, 30, 30)
_MAX_SIZE = 4096  # pixels, per side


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
    with Stage(replay) as stage:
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
