"""The camera of a rendered run: PyBullet's view and projection, and projecting points.

:meth:`Camera.project` puts 3-D points at the pixels where TinyRenderer draws them, so paths
can be drawn over a rendered image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from scenarios.errors import ScenarioInputError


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
