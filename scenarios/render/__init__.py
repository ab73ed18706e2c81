"""Rendering an executed run headless: a GIF of the logged joint trajectory.

- :mod:`scenarios.render.gif`: :func:`render_run` (a run folder -> ``run.gif``) and
  :func:`render_frames`;
- :mod:`scenarios.render.replay`: :func:`load_replay`, what a run folder holds for a replay;
- :mod:`scenarios.render.stage`: the PyBullet scene (arm with meshes, floor, boxes, plan markers);
- :mod:`scenarios.render.camera`: :class:`Camera`, PyBullet's view and projection.
"""

from scenarios.render.camera import Camera
from scenarios.render.gif import render_frames, render_run
from scenarios.render.replay import RunReplay, load_replay

__all__ = ["Camera", "RunReplay", "load_replay", "render_frames", "render_run"]
