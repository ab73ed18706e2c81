"""``python -m scenarios render RUN_DIR``: a GIF of an executed run (:func:`render_run`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from PIL import Image

from scenarios.cli import values
from scenarios.cli.contract import EXIT_OK
from scenarios.render.camera import Camera
from scenarios.render.gif import render_run


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``render`` command."""
    defaults = Camera()
    p = subparsers.add_parser(
        "render", help="render an executed run as a GIF, headless",
        description="Replay a run folder's joint trajectory headless (PyBullet TinyRenderer) "
                    "and write a GIF with the planned (green) and executed (red) TCP paths.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="run folder (log.parquet)")
    p.add_argument("--out", type=Path, default=Path("run.gif"),
                   help="GIF file (relative: inside RUN_DIR)")
    p.add_argument("--fps", type=values.positive_float, default=10.0,
                   help="frames per second, at most 100")
    p.add_argument("--speed", type=values.positive_float, default=1.0,
                   help="playback speed / real time")
    p.add_argument("--width", type=int, default=320, help="pixels")
    p.add_argument("--height", type=int, default=240, help="pixels")
    p.add_argument("--distance", type=values.positive_float, default=defaults.distance,
                   help="camera (m)")
    p.add_argument("--yaw", type=values.finite_float, default=defaults.yaw_deg,
                   help="camera yaw (deg)")
    p.add_argument("--pitch", type=values.finite_float, default=defaults.pitch_deg,
                   help="camera pitch (deg)")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Write the GIF and say how many frames of what size it holds."""
    camera = Camera(distance=args.distance, yaw_deg=args.yaw, pitch_deg=args.pitch)
    path = render_run(args.run_dir, args.out, args.fps, args.width, args.height,
                      speed=args.speed, camera=camera)
    with Image.open(path) as gif:
        print(f"{path}: {gif.n_frames} frames, {gif.size[0]}x{gif.size[1]} pixels")
    return EXIT_OK
