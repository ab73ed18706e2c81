"""The PyBullet scene a run is rendered in: the arm with its visual meshes, the floor, the
boxes and markers along the planned path, in a private DIRECT client.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from controllers.panda import ARM_JOINT_NAMES, panda_urdf_path
from scenarios.render.replay import RunReplay

PLAN_RGBA = (0.1, 0.7, 0.2, 1.0)
FLOOR_RGBA = (0.86, 0.88, 0.92, 1.0)
_N_MARKERS = 60  # spheres along the planned path
_MARKER_RADIUS = 0.007  # m


class Stage:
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

    def __enter__(self) -> Stage:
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
