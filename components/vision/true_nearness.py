"""Ground-truth nearness on the vision block's photoreceptor grid, from a distance image.

The renderer's ``distance`` output is, per fisheye pixel, the distance [m] from the camera to the
first surface along that pixel's ray (0 outside the image circle and where nothing is hit). This
module maps such an image onto the same 116 x 116 azimuth/elevation receptor grid as
:class:`components.vision.retina.Retina` (same :class:`components.lens.EquisolidLens`, same
:class:`components.vision.retina.RetinaConfig`), so the EMD nearness map ``mu_r`` and the true
nearness can be compared receptor by receptor.

Units and conventions (those of :mod:`components.lens` and :mod:`components.vision.retina`):

* distances in m, nearness in 1/m, angles in rad, optic-flow magnitudes in rad/s;
* camera frame x forward (optical axis), y left, z up; azimuth ``phi`` positive to the **left**,
  elevation ``epsilon`` positive up;
* receptor maps are (n, n) with row 0 = top (+86.25 deg elevation) and column 0 = left
  (+86.25 deg azimuth), exactly as the vision block's ``nearness`` output;
* true nearness is ``1 / d``, and 0 where nothing is hit (``d <= 0`` or not finite) and where a
  surface is masked out (``exclude_floor``).

Sampling (``method``):

* ``"nearest"`` (default): each receptor takes the fisheye pixel nearest to the projection of its
  centre direction (``lens.project`` of ``direction_from_angles(phi, epsilon)``, rounded). No
  distances are invented at silhouettes; a receptor sees exactly one surface.
* ``"retina"``: per-pixel nearness ``1 / d`` first, then the vision block's own
  :class:`Retina` (bilinear remap onto the 0.5 deg grid, Gaussian acceptance filter 1.64 deg
  FWHM, sampled at the receptor centres): the acceptance-weighted mean nearness each receptor
  integrates. Both agree away from silhouettes.

The floor test (``exclude_floor``) needs the camera height: the camera is head-stabilised (roll =
pitch = 0, ``components/dynamics/README.md``), so the hit point's height is
``camera_z + d * dz`` with ``dz`` the pixel ray's camera-frame z component; a pixel is floor
when that is within ``floor_tolerance_m + floor_tolerance_rel * d`` of ``floor_z``.
"""

from __future__ import annotations

import math

import numpy as np

from components.lens import EquisolidLens, direction_from_angles
from components.vision.retina import Retina, RetinaConfig

METHODS = ("nearest", "retina")


class TrueNearness:
    """Distance images (H, W) [m] -> true nearness maps on the receptor grid (n, n) [1/m].

    ``lens`` and ``config`` must be those of the vision block (defaults: 400 x 400 px, 192 deg;
    116 receptors 1.5 deg apart).
    """

    def __init__(
        self,
        lens: EquisolidLens | None = None,
        config: RetinaConfig | None = None,
        method: str = "nearest",
    ):
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        self.lens = lens if lens is not None else EquisolidLens()
        self.config = config if config is not None else RetinaConfig()
        self.method = method
        angles = self.config.receptor_angles()
        #: receptor azimuth per column / elevation per row [rad] (column 0 left, row 0 top)
        self.azimuth = angles
        self.elevation = angles.copy()
        #: unit camera-frame receptor centre directions (n, n, 3)
        self.directions = direction_from_angles(angles[None, :], angles[:, None])
        column, row, inside = self.lens.project(self.directions)
        if not np.all(inside):
            raise ValueError("the receptor array reaches beyond the lens' field of view")
        self.columns = np.clip(np.rint(column).astype(np.int64), 0, self.lens.width - 1)
        self.rows = np.clip(np.rint(row).astype(np.int64), 0, self.lens.height - 1)
        rows, cols = np.mgrid[0 : self.lens.height, 0 : self.lens.width]
        pixel_directions, _ = self.lens.unproject(cols, rows)
        #: camera-frame z component of every pixel's ray (H, W)
        self.pixel_dz = pixel_directions[..., 2]
        self._retina = Retina(self.lens, self.config) if method == "retina" else None

    def pixel_nearness(
        self,
        distance: np.ndarray,
        camera_z: float | None = None,
        exclude_floor: bool = False,
        floor_z: float = 0.0,
        floor_tolerance_m: float = 0.02,
        floor_tolerance_rel: float = 0.01,
    ) -> np.ndarray:
        """Per-pixel ``1 / d`` (H, W) float64 [1/m]; 0 where nothing is hit or on the masked floor."""
        d = np.asarray(distance, dtype=np.float64)
        if d.shape != (self.lens.height, self.lens.width):
            raise ValueError(
                f"distance image has shape {d.shape}, the lens is "
                f"{self.lens.height} x {self.lens.width}"
            )
        hit = np.isfinite(d) & (d > 0.0)
        if exclude_floor:
            if camera_z is None:
                raise ValueError("exclude_floor needs camera_z [m]")
            reach = np.where(hit, d, 0.0)
            z = float(camera_z) + reach * self.pixel_dz  # hit height, camera level
            hit &= np.abs(z - floor_z) > floor_tolerance_m + floor_tolerance_rel * reach
        out = np.zeros(d.shape)
        np.divide(1.0, d, out=out, where=hit)
        return out

    def sample(self, pixel_map: np.ndarray) -> np.ndarray:
        """Any per-pixel map (H, W) -> receptor grid (n, n) float64 with this object's method."""
        if self._retina is not None:
            return self._retina(np.asarray(pixel_map, dtype=np.float32)).astype(np.float64)
        return np.asarray(pixel_map, dtype=np.float64)[self.rows, self.columns]

    def nearness(self, distance: np.ndarray, **floor) -> np.ndarray:
        """True nearness ``1 / d`` on the receptor grid (n, n) float64 [1/m]; ``floor``: the
        keyword arguments of :meth:`pixel_nearness` (camera_z, exclude_floor, ...)."""
        return self.sample(self.pixel_nearness(distance, **floor))

    def off_axis_sine(self, heading: np.ndarray | None = None) -> np.ndarray:
        """``|sin beta|`` per receptor (n, n): beta = angle between the receptor direction and
        the translation direction ``heading`` (camera frame, default the optical axis +x).
        At elevation 0 with the default heading this is ``|sin phi|``."""
        h = np.array([1.0, 0.0, 0.0]) if heading is None else np.asarray(heading, float)
        h = h / np.linalg.norm(h)
        cosine = np.clip(self.directions @ h, -1.0, 1.0)
        return np.sqrt(1.0 - cosine**2)

    def flow_magnitude(
        self,
        nearness: np.ndarray,
        velocity: np.ndarray,
        yaw_rate: float,
    ) -> np.ndarray:
        """Ideal optic-flow magnitude [rad/s] per receptor (n, n) for a camera translating with
        ``velocity`` (camera frame, m/s) and yawing at ``yaw_rate`` (rad/s, + left) past
        surfaces of true ``nearness`` (n, n) [1/m]: ``|-(T - (T.r) r) / d - omega x r|``.
        Receptors with nearness 0 (nothing hit, or a masked surface) get 0: no visible flow."""
        r = self.directions
        t = np.asarray(velocity, dtype=np.float64)
        translational = -(t[None, None, :] - (r @ t)[..., None] * r) * nearness[..., None]
        omega = np.array([0.0, 0.0, float(yaw_rate)])
        rotational = -np.cross(omega[None, None, :], r)
        magnitude = np.linalg.norm(translational + rotational, axis=-1)
        return np.where(nearness > 0.0, magnitude, 0.0)


def azimuth_profile(receptor_map: np.ndarray) -> np.ndarray:
    """Mean over elevation (rows) per azimuth column (n,), the input of eq. 2."""
    return np.asarray(receptor_map, dtype=np.float64).mean(axis=0)


def comanv(
    profile: np.ndarray, azimuth: np.ndarray, reduction: str = "mean"
) -> tuple[float, float]:
    """Eq. 2 on an azimuth profile: ``s * sum_phi m(phi) (cos phi, sin phi)``, s = 1/n
    (``"mean"``, the vision block's default) or 1 (``"sum"``); (forward, left)."""
    if reduction not in ("mean", "sum"):
        raise ValueError(f"reduction must be 'mean' or 'sum', got {reduction!r}")
    m = np.asarray(profile, dtype=np.float64)
    a = np.asarray(azimuth, dtype=np.float64)
    scale = 1.0 / m.size if reduction == "mean" else 1.0
    return float(scale * np.sum(m * np.cos(a))), float(scale * np.sum(m * np.sin(a)))


def comanv_direction(vector: tuple[float, float]) -> float:
    """Direction psi = atan2(left, forward) [rad, + left] of a COMANV vector."""
    return math.atan2(vector[1], vector[0])


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of two equal-length vectors; nan if either is constant."""
    a = np.asarray(a, dtype=np.float64) - np.mean(a)
    b = np.asarray(b, dtype=np.float64) - np.mean(b)
    denominator = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
    return float(np.sum(a * b) / denominator) if denominator > 0 else float("nan")
