"""Eq. 2's azimuths (``comanv_azimuth``) and the per-frame normalisation on synthetic maps.

The maps are column profiles m(phi) (the elevation mean that eq. 2 uses), broadcast over all
rows: a true-nearness-like wall ``|sin phi| / d`` (a wall at perpendicular distance d) and a
Gaussian bump (an object at one azimuth). Signs: azimuth and CAD + left, so an object to the
left must give CAD < 0 (turn right).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.vision.controller import ControllerConfig, DirectionController
from components.vision.retina import Retina

AZIMUTH = Retina().azimuth  # +86.25 .. -86.25 deg
FOV = math.radians(174.0)
WALL_DISTANCE = 2.0  # m


def nearness_map(column: np.ndarray) -> np.ndarray:
    return np.tile(column.astype(np.float32), (AZIMUTH.size, 1))


def wall(side: str) -> np.ndarray:
    """Nearness of a wall parallel to the optical axis, WALL_DISTANCE to the left or right."""
    mask = AZIMUTH > 0 if side == "left" else AZIMUTH < 0
    return np.where(mask, np.abs(np.sin(AZIMUTH)) / WALL_DISTANCE, 0.0)


def bump(azimuth_deg: float, width_deg: float = 8.0) -> np.ndarray:
    return np.exp(-0.5 * ((AZIMUTH - math.radians(azimuth_deg)) / math.radians(width_deg)) ** 2)


def cad_deg(column: np.ndarray, comanv_azimuth: str, **config) -> float:
    controller = DirectionController(
        AZIMUTH,
        ControllerConfig(cad_reading="opposite_scaled", comanv_azimuth=comanv_azimuth, **config),
    )
    return math.degrees(controller(nearness_map(column), 0.0).cad)


def test_stretched_azimuths_span_the_full_circle():
    controller = DirectionController(AZIMUTH, ControllerConfig(comanv_azimuth="stretched"))
    stretched = np.degrees(controller.comanv_azimuth)
    assert stretched[0] == pytest.approx(86.25 * 360 / 174)  # 178.4 deg: column 0 = left
    assert stretched[-1] == pytest.approx(-86.25 * 360 / 174)
    assert np.allclose(np.diff(stretched), -1.5 * 360 / 174)
    camera = DirectionController(AZIMUTH, ControllerConfig(comanv_azimuth="camera"))
    assert np.allclose(camera.comanv_azimuth, AZIMUTH)


@pytest.mark.parametrize("offset_deg, turn", [(3.0, -1), (-3.0, +1)])
def test_head_on_object_turns_hard_away(offset_deg, turn):
    """An object just off the optical axis: the opposite vector of a forward COMANV, compressed
    into the field of view: nearly theta/2 = 87 deg, away from the object's side."""
    cad = cad_deg(bump(offset_deg), "stretched")
    assert np.sign(cad) == turn
    assert 80.0 < abs(cad) <= 87.0


@pytest.mark.parametrize("azimuth_deg", [30.0, 45.0, 60.0])
def test_object_to_one_side_turns_away_from_it(azimuth_deg):
    left = cad_deg(bump(azimuth_deg), "stretched")
    right = cad_deg(bump(-azimuth_deg), "stretched")
    assert left < 0 < right
    assert left == pytest.approx(-right, abs=1e-3)  # mirror-symmetric
    # the opposite of the stretched angle, compressed: (azimuth x 360/174 - 180) x 174/360
    assert left == pytest.approx(azimuth_deg - 87.0, abs=0.5)


def test_walls_on_both_sides_point_comanv_backwards_and_do_not_turn():
    """The reading's point: a corridor's side walls make COMANV point backwards, so the
    opposite vector points ahead (CAD ~ 0), where with camera azimuths the same symmetric walls
    make COMANV point ahead and the opposite vector a turn of ~87 deg (the zig-zag)."""
    corridor = wall("left") + wall("right")
    stretched = DirectionController(
        AZIMUTH, ControllerConfig(cad_reading="opposite_scaled", comanv_azimuth="stretched")
    )(nearness_map(corridor), 0.0)
    assert stretched.comanv[0] < -0.5 * stretched.can_measured  # points backwards
    assert abs(math.degrees(stretched.cad)) < 0.5
    assert abs(cad_deg(corridor, "camera")) > 80.0


def test_wall_on_one_side_gives_a_mild_turn_away():
    left = cad_deg(wall("left"), "stretched")
    right = cad_deg(wall("right"), "stretched")
    assert -45.0 < left < -15.0 and left == pytest.approx(-right, abs=1e-3)
    assert abs(cad_deg(wall("left"), "camera")) > abs(left) + 15.0  # camera azimuths: harder


def test_object_ahead_between_walls_still_turns_away_from_it():
    """An object slightly left of ahead in a corridor: a clear right turn with stretched
    azimuths (the walls weaken CAN, they do not cancel the side)."""
    cad = cad_deg(wall("left") + wall("right") + 2.0 * bump(3.0), "stretched")
    assert cad < -45.0


def test_minmax_normalisation_ignores_the_maps_scale_and_offset():
    rng = np.random.default_rng(3)
    column = wall("left") + bump(-20.0) + rng.uniform(0.0, 0.05, AZIMUTH.size)
    controller = DirectionController(
        AZIMUTH, ControllerConfig(comanv_azimuth="stretched", normalisation="minmax")
    )
    reference = controller(nearness_map(column), 0.0)
    scaled = controller(nearness_map(37.0 * column + 5.0), 0.0)
    assert scaled.can_measured == pytest.approx(reference.can_measured, rel=1e-4)
    assert scaled.cad == pytest.approx(reference.cad, abs=1e-4)
    assert 0.0 < reference.can_measured <= 1.0  # a mean of unit vectors weighted by [0, 1]
    plain = DirectionController(AZIMUTH, ControllerConfig(comanv_azimuth="stretched"))
    assert plain(nearness_map(37.0 * column), 0.0).can_measured == pytest.approx(
        37.0 * plain(nearness_map(column), 0.0).can_measured, rel=1e-4
    )
    flat = controller(nearness_map(np.full(AZIMUTH.size, 4.0)), 0.0)
    assert flat.can_measured == 0.0  # nothing stands out: no avoidance


def test_unknown_options_are_rejected():
    with pytest.raises(ValueError, match="comanv_azimuth must be one of"):
        ControllerConfig(comanv_azimuth="panoramic")
    with pytest.raises(ValueError, match="normalisation must be one of"):
        ControllerConfig(normalisation="zscore")
