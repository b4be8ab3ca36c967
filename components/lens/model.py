"""The equisolid fisheye lens model shared by the renderer (which makes images with it) and the
vision block (which undoes it).

Camera frame: x forward along the optical axis, y to the left, z up (right-handed). A direction
``d = (dx, dy, dz)`` makes the angle ``theta = arccos(dx / |d|)`` with the optical axis; the
equisolid law puts it at radius ``r = 2 f sin(theta / 2)`` pixels from the image centre.

Image convention: row 0 is the top of the image (up, +z), column 0 is the left (+y), pixel
centres at integer coordinates, the optical axis at ``((width - 1) / 2, (height - 1) / 2)``.
So a point up-left of the axis lands at a smaller row and a smaller column than the centre.

Azimuth/elevation convention (used by the vision block): azimuth ``phi`` is positive to the left
(counter-clockwise seen from above, like yaw), elevation ``epsilon`` is positive up;
``d = (cos e cos phi, cos e sin phi, sin e)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EquisolidLens:
    """Equisolid fisheye: ``r = 2 f sin(theta / 2)``.

    ``fov_deg`` is the full field of view along the image diagonal-free horizontal and vertical
    axes (paper: 192 deg); the image circle of radius ``min(width, height) / 2`` pixels is
    reached at ``theta = fov / 2``.
    """

    width: int = 400
    height: int = 400
    fov_deg: float = 192.0

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError("lens width and height must be positive")
        if not 0.0 < self.fov_deg < 360.0:
            raise ValueError("lens fov_deg must be in (0, 360)")

    @property
    def focal_px(self) -> float:
        """f in pixels such that the image circle edge is at theta = fov / 2."""
        return self.circle_radius_px / (2.0 * math.sin(math.radians(self.fov_deg) / 4.0))

    @property
    def circle_radius_px(self) -> float:
        return min(self.width, self.height) / 2.0

    @property
    def center_px(self) -> tuple[float, float]:
        """(column, row) of the optical axis."""
        return (self.width - 1) / 2.0, (self.height - 1) / 2.0

    @property
    def max_theta(self) -> float:
        return math.radians(self.fov_deg) / 2.0

    def project(self, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera-frame directions (..., 3) -> (column, row, inside) pixel coordinates.

        ``inside`` is False for directions beyond the field of view.
        """
        d = np.asarray(directions, dtype=np.float64)
        norm = np.linalg.norm(d, axis=-1)
        dx, dy, dz = d[..., 0] / norm, d[..., 1] / norm, d[..., 2] / norm
        theta = np.arccos(np.clip(dx, -1.0, 1.0))
        r = 2.0 * self.focal_px * np.sin(theta / 2.0)
        lateral = np.hypot(dy, dz)
        safe = np.where(lateral > 0, lateral, 1.0)
        cx, cy = self.center_px
        column = cx - r * np.where(lateral > 0, dy / safe, 0.0)
        row = cy - r * np.where(lateral > 0, dz / safe, 0.0)
        return column, row, theta <= self.max_theta

    def unproject(self, column: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates -> (unit camera-frame directions (..., 3), inside-circle mask)."""
        cx, cy = self.center_px
        u = cx - np.asarray(column, dtype=np.float64)  # towards +y (left)
        v = cy - np.asarray(row, dtype=np.float64)  # towards +z (up)
        r = np.hypot(u, v)
        s = np.clip(r / (2.0 * self.focal_px), 0.0, 1.0)
        theta = 2.0 * np.arcsin(s)
        safe = np.where(r > 0, r, 1.0)
        sin_t = np.sin(theta)
        directions = np.stack(
            [
                np.cos(theta),
                sin_t * np.where(r > 0, u / safe, 0.0),
                sin_t * np.where(r > 0, v / safe, 0.0),
            ],
            axis=-1,
        )
        return directions, theta <= self.max_theta + 1e-12

    def pixel_of(self, azimuth: np.ndarray, elevation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(column, row) of azimuth/elevation directions [rad] (conventions in the module doc)."""
        return self.project(direction_from_angles(azimuth, elevation))[:2]


def direction_from_angles(azimuth: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    """Unit camera-frame direction (..., 3) for azimuth (left positive) and elevation (up) [rad]."""
    azimuth = np.asarray(azimuth, dtype=np.float64)
    elevation = np.asarray(elevation, dtype=np.float64)
    return np.stack(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation) * np.ones_like(azimuth),
        ],
        axis=-1,
    )
