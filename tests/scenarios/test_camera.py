"""The render camera: points projected where PyBullet's TinyRenderer draws them."""

import numpy as np
import pybullet as pb
import pytest

from scenarios.render.camera import Camera

WIDTH, HEIGHT = 320, 240


def test_projection_matches_the_renderer():
    """A sphere rendered by TinyRenderer appears where Camera.project puts its centre."""
    camera = Camera(target=(0.3, 0.0, 0.4), distance=1.2, yaw_deg=30.0, pitch_deg=-25.0)
    points = np.array([[0.45, 0.1, 0.5], [0.2, -0.2, 0.3], [0.5, 0.05, 0.2]])
    cid = pb.connect(pb.DIRECT)
    try:
        shape = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.015, rgbaColor=[1, 0, 0, 1],
                                     physicsClientId=cid)
        bodies = [pb.createMultiBody(baseVisualShapeIndex=shape, basePosition=p.tolist(),
                                     physicsClientId=cid) for p in points]
        *_, seg = pb.getCameraImage(WIDTH, HEIGHT, camera.view_matrix(),
                                    camera.projection_matrix(WIDTH, HEIGHT),
                                    renderer=pb.ER_TINY_RENDERER, physicsClientId=cid)
    finally:
        pb.disconnect(physicsClientId=cid)
    seg = np.reshape(seg, (HEIGHT, WIDTH))
    projected = camera.project(points, WIDTH, HEIGHT)
    for body, (c, r) in zip(bodies, projected, strict=True):
        rows, cols = np.nonzero(seg == body)
        assert rows.size > 5
        # The centroid of a sphere's pixels is its centre's projection to within the
        # perspective bias (the sphere is a few pixels across), well under half a pixel.
        assert cols.mean() == pytest.approx(c, abs=0.4)
        assert rows.mean() == pytest.approx(r, abs=0.4)
