"""Headless rendering of an executed run: a GIF replaying the logged joint trajectory.

The run folder's ``log.parquet`` gives the measured joint positions ``q`` at every control tick;
:func:`render_run` replays them at a few frames per second on a Panda loaded with its visual
meshes in a private PyBullet client (DIRECT mode) and draws each frame with PyBullet's software
TinyRenderer, so no display or GPU is needed. The planned path (``plan.csv``) is shown as small
green spheres, which the renderer hides correctly behind the arm (PyBullet's debug lines are
not rendered by TinyRenderer); the executed TCP path so far is drawn over the image in red with
Pillow, with the time and phase. Pillow writes the GIF.

``python -m scenarios render RUN_DIR`` writes ``RUN_DIR/run.gif``.

The camera is in :mod:`scenarios.render.camera`, the reading of the run folder in
:mod:`scenarios.render.replay` and the PyBullet scene in :mod:`scenarios.render.stage`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from executor.sim import SceneBox
from scenarios.errors import ScenarioInputError
from scenarios.render.camera import Camera
from scenarios.render.replay import RunReplay, frame_ticks, load_replay
from scenarios.render.stage import Stage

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
