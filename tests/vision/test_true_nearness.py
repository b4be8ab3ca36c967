"""Distance image -> true nearness on the receptor grid (components/vision/true_nearness.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.lens import EquisolidLens
from components.vision.true_nearness import (
    TrueNearness,
    azimuth_profile,
    comanv,
    comanv_direction,
    pearson,
)


@pytest.fixture(scope="module")
def lens():
    return EquisolidLens()


@pytest.fixture(scope="module")
def rays(lens):
    """Unit camera-frame direction of every fisheye pixel (H, W, 3) and the inside mask."""
    rows, cols = np.mgrid[0 : lens.height, 0 : lens.width]
    return lens.unproject(cols, rows)


def plane_distance(rays, axis: int, value: float) -> np.ndarray:
    """Distance image of the plane ``x_axis = value`` (camera frame); 0 where it is not hit."""
    directions, inside = rays
    component = directions[..., axis]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = value / component
    return np.where(inside & (d > 0) & np.isfinite(d), d, 0.0).astype(np.float32)


@pytest.fixture(scope="module")
def nearest(lens):
    return TrueNearness(lens)


def test_receptor_grid_matches_the_retina(nearest):
    assert nearest.azimuth.shape == (116,)
    assert nearest.azimuth[0] == pytest.approx(math.radians(86.25))  # column 0 = left
    assert nearest.elevation[0] == pytest.approx(math.radians(86.25))  # row 0 = top
    # the centre receptors (+-0.75 deg) land next to the optical axis (199.5, 199.5)
    assert nearest.columns[57, 57] in (198, 199) and nearest.columns[58, 58] in (200, 201)
    assert nearest.rows[57, 57] < nearest.rows[58, 58]


def test_frontal_wall_gives_cos_over_distance(nearest, rays):
    distance = 2.5  # wall x = 2.5 m in front of the camera
    near = nearest.nearness(plane_distance(rays, 0, distance))
    # next to the optical axis: 1 / d
    assert near[57, 57] == pytest.approx(1.0 / distance, rel=2e-3)
    assert near[58, 58] == pytest.approx(0.4, rel=2e-3)
    # everywhere within 60 deg of the axis: cos(eps) cos(phi) / d (nearest pixel: <= 2 %)
    phi = nearest.azimuth[None, :]
    eps = nearest.elevation[:, None]
    expected = np.cos(eps) * np.cos(phi) / distance
    centre = (np.abs(phi) < math.radians(60)) & (np.abs(eps) < math.radians(60))
    assert np.allclose(near[centre], expected[centre], rtol=0.02)
    # left/right symmetric: COMANV straight ahead
    psi = comanv_direction(comanv(azimuth_profile(near), nearest.azimuth))
    assert abs(math.degrees(psi)) < 0.2


def test_left_wall_is_on_the_left_and_nothing_hit_is_zero(nearest, rays):
    side = 1.6  # wall y = +1.6 m (left of the camera); to the right nothing is hit
    near = nearest.nearness(plane_distance(rays, 1, side))
    right = nearest.azimuth < 0
    assert np.all(near[:, right] == 0.0)
    # column 0 = azimuth +86.25 deg, row 57 = elevation +0.75 deg
    expected = math.cos(math.radians(0.75)) * math.sin(math.radians(86.25)) / side
    assert near[57, 0] == pytest.approx(expected, rel=0.01)
    profile = azimuth_profile(near)
    assert np.argmax(profile) == 0 and profile[0] > 0.3
    forward, left = comanv(profile, nearest.azimuth)
    assert left > 0 and comanv_direction((forward, left)) > math.radians(30)
    # the eq. 2 reductions differ by n
    assert comanv(profile, nearest.azimuth, "sum")[1] == pytest.approx(116 * left)


def test_floor_is_masked_by_hit_height(nearest, rays):
    height = 0.4
    floor = plane_distance(rays, 2, -height)  # floor 0.4 m below the camera
    ceiling = plane_distance(rays, 2, 3.0)  # ceiling 3 m above
    distance = np.where(floor > 0, floor, ceiling)
    near = nearest.nearness(distance)
    # straight down-ish receptor (elevation -86.25 deg): 1 / (0.4 / sin 86.25)
    assert near[-1, 57] == pytest.approx(math.sin(math.radians(86.25)) / height, rel=0.01)
    masked = nearest.nearness(distance, camera_z=height, exclude_floor=True)
    below = nearest.elevation < 0
    assert np.all(masked[below] == 0.0)
    assert np.allclose(masked[~below], near[~below])
    assert masked[0, 57] == pytest.approx(math.sin(math.radians(86.25)) / 3.0, rel=0.01)
    with pytest.raises(ValueError, match="camera_z"):
        nearest.nearness(distance, exclude_floor=True)


def test_retina_method_agrees_away_from_edges(lens, nearest, rays):
    distance = 3.0
    image = plane_distance(rays, 0, distance)
    acceptance = TrueNearness(lens, method="retina").nearness(image)
    point = nearest.nearness(image)
    expected = np.cos(nearest.elevation)[:, None] * np.cos(nearest.azimuth)[None, :] / distance
    inner = slice(10, 106)  # within +-72 deg of the axis
    # bilinear remap + acceptance filter: 0.1 %; nearest pixel: 5 % (1/cos is steep off-axis)
    assert np.allclose(acceptance[inner, inner], expected[inner, inner], rtol=1e-3)
    assert np.allclose(point[inner, inner], expected[inner, inner], rtol=0.05)
    assert pearson(azimuth_profile(acceptance), azimuth_profile(point)) > 0.999


def test_translational_weight_and_flow(nearest):
    sine = nearest.off_axis_sine()
    assert sine[57, 0] == pytest.approx(
        math.sqrt(1 - (math.cos(math.radians(0.75)) * math.cos(math.radians(86.25))) ** 2)
    )
    assert sine[57, 57] == pytest.approx(math.radians(0.75 * math.sqrt(2)), rel=1e-3)
    near = np.full((116, 116), 0.5)  # every receptor sees a surface 2 m away
    flow = nearest.flow_magnitude(near, velocity=[0.2, 0.0, 0.0], yaw_rate=0.0)
    assert np.allclose(flow, 0.2 * 0.5 * sine)  # v sin(beta) / d
    spin = nearest.flow_magnitude(near, velocity=[0.0, 0.0, 0.0], yaw_rate=0.1)
    assert np.allclose(spin, 0.1 * np.cos(nearest.elevation)[:, None] * np.ones((1, 116)))
    near[:, :10] = 0.0  # nothing seen: no visible flow
    assert np.all(nearest.flow_magnitude(near, [0.2, 0, 0], 0.1)[:, :10] == 0.0)


def test_pearson_and_bad_input(nearest):
    assert pearson([1, 2, 3], [2, 4, 6]) == pytest.approx(1.0)
    assert pearson([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    assert math.isnan(pearson([1, 1, 1], [1, 2, 3]))
    with pytest.raises(ValueError, match="shape"):
        nearest.nearness(np.ones((10, 10), np.float32))
    with pytest.raises(ValueError, match="method"):
        TrueNearness(method="bilinear")
