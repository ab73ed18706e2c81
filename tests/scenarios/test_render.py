"""Headless GIF rendering of a run: frames, size, timing, and that what is drawn is the robot.

A quarter circle is executed once (a fraction of a second simulated) and rendered; PyBullet's
segmentation mask, rendered here independently with the same camera, says where the arm is.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from PIL import Image

from controllers.panda_description import ARM_JOINT_NAMES, panda_urdf_path
from executor.execution import execute
from executor.plan import circle_plan
from executor.settings import ExecutorSettings
from scenarios.errors import ScenarioInputError
from scenarios.render.camera import Camera
from scenarios.render.gif import framed_camera, render_frames, render_run
from scenarios.render.replay import frame_ticks, load_replay
from scenarios.render.stage import path_markers

WIDTH, HEIGHT, FPS = 320, 240, 10


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    plan = circle_plan(center=(0.45, 0.0, 0.45), radius=0.1, frequency_hz=1.0, turns=0.25,
                       ease_s=0.1)
    result = execute(plan, ExecutorSettings(settle_s=0.05, plots=False), out)
    assert result.ok
    return out


@pytest.fixture(scope="module")
def gif(run_dir):
    path = render_run(run_dir, fps=FPS, width=WIDTH, height=HEIGHT)
    with Image.open(path) as im:
        frames, durations = [], []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
            frames.append(np.asarray(im.convert("RGB")).astype(int))
    return path, frames, durations


def _robot_mask(q: np.ndarray, camera: Camera) -> np.ndarray:
    """Pixels covered by the arm at ``q``, from PyBullet's segmentation buffer."""
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(panda_urdf_path()), useFixedBase=True, physicsClientId=cid)
        joints = {pb.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j
                  for j in range(pb.getNumJoints(body, physicsClientId=cid))}
        for name, qj in zip(ARM_JOINT_NAMES, q, strict=True):
            pb.resetJointState(body, joints[name], qj, physicsClientId=cid)
        *_, seg = pb.getCameraImage(WIDTH, HEIGHT, camera.view_matrix(),
                                    camera.projection_matrix(WIDTH, HEIGHT),
                                    renderer=pb.ER_TINY_RENDERER, physicsClientId=cid)
    finally:
        pb.disconnect(physicsClientId=cid)
    return (np.reshape(seg, (HEIGHT, WIDTH)) & ((1 << 24) - 1)) == body


def test_gif_has_the_frames_size_and_timing_asked_for(run_dir, gif):
    path, frames, durations = gif
    assert path == run_dir / "run.gif"
    replay = load_replay(run_dir)
    duration = replay.t[-1] - replay.t[0]
    assert len(frames) == len(frame_ticks(replay.t, FPS)) > 1
    assert len(frames) in (int(duration * FPS) + 1, int(duration * FPS) + 2)
    assert all(f.shape == (HEIGHT, WIDTH, 3) for f in frames)
    assert durations == [1000 // FPS] * len(frames)


def test_the_robot_is_drawn_where_pybullet_says_it_is(run_dir, gif):
    _, frames, _ = gif
    replay = load_replay(run_dir)
    camera = framed_camera(replay)
    first, last = frames[0], frames[-1]
    masks = [_robot_mask(replay.q[0], camera), _robot_mask(replay.q[-1], camera)]
    assert all(m.mean() > 0.02 for m in masks), "the arm must cover part of the image"
    # Pixels of the arm are not the background's (white sky, light floor, near-grey robot
    # meshes: compare with the most common colour of the frame outside the arm).
    background = np.median(last[~masks[1]], axis=0)
    assert np.abs(last[masks[1]] - background).sum(axis=1).mean() > 20
    changed = np.abs(last - first).sum(axis=2) > 30
    changed[:16] = False  # the time label
    # The executed TCP path is drawn in the last frame only: leave its pixels out.
    trail = camera.project(replay.tcp, WIDTH, HEIGHT)
    cols, rows = np.meshgrid(np.arange(WIDTH), np.arange(HEIGHT))
    for c, r in trail[::5]:
        changed &= (cols - c) ** 2 + (rows - r) ** 2 > 16
    assert changed.sum() > 50, "the arm moved between the first and the last frame"
    assert (changed & (masks[0] | masks[1])).sum() / changed.sum() > 0.9


def test_scene_boxes_are_rendered(run_dir):
    replay = load_replay(run_dir, scene=[{"half_extents": (0.1, 0.1, 0.1),
                                          "position": (0.45, -0.3, 0.1),
                                          "rgba": (0.0, 0.0, 1.0, 1.0)}])
    (frame,) = render_frames(replay, np.array([0]), WIDTH, HEIGHT)
    blue = (frame[..., 2] > 150) & (frame[..., 0] < 60) & (frame[..., 1] < 60)
    assert blue.sum() > 100
    (plain,) = render_frames(load_replay(run_dir), np.array([0]), WIDTH, HEIGHT)
    plain_blue = (plain[..., 2] > 150) & (plain[..., 0] < 60) & (plain[..., 1] < 60)
    assert plain_blue.sum() == 0


def test_path_markers_are_evenly_spaced_along_the_path():
    phase = np.linspace(0.0, 1.5 * np.pi, 400) ** 2 / (1.5 * np.pi)  # uneven sampling
    path = np.column_stack([np.cos(phase), np.sin(phase), np.zeros_like(phase)])
    markers = path_markers(path, 10)
    np.testing.assert_allclose(markers[[0, -1]], path[[0, -1]])
    np.testing.assert_allclose(np.linalg.norm(markers[:, :2], axis=1), 1.0, atol=1e-4)
    angles = np.unwrap(np.arctan2(markers[:, 1], markers[:, 0]))
    np.testing.assert_allclose(np.diff(angles), 1.5 * np.pi / 9, rtol=1e-3)
    np.testing.assert_allclose(path_markers(np.zeros((5, 3)), 3), 0.0)


def test_bad_input_is_rejected(run_dir, tmp_path):
    with pytest.raises(ScenarioInputError, match="no log.parquet"):
        render_run(tmp_path)
    (tmp_path / "log.parquet").write_text("not parquet")
    with pytest.raises(ScenarioInputError, match="not a readable run log"):
        render_run(tmp_path)
    for kwargs in ({"fps": 0}, {"width": 8}, {"height": 2.5}, {"speed": -1.0}):
        with pytest.raises(ScenarioInputError):
            render_run(run_dir, **kwargs)
    with pytest.raises(ScenarioInputError, match="bad scene"):
        load_replay(run_dir, scene=[{"position": (0, 0, 0)}])


