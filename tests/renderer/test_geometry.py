"""Lens geometry of real OpenGL renders: markers land where components.lens predicts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.lens import direction_from_angles
from components.renderer.cubemap import plan_cube_atlas

CAMERA = np.array([0.0, 0.0, 1.0])

# (azimuth, elevation) [deg] in the camera frame, covering the centre, every face and the edge
DIRECTIONS = [
    (0.0, 0.0),
    (30.0, 20.0),
    (-50.0, -35.0),
    (90.0, 0.0),  # theta 90: straight left, on the +y face
    (-93.0, 0.0),  # theta 93, right
    (0.0, 95.0),  # theta 95, up and slightly behind
    (0.0, -94.0),  # theta 94, down
    (44.0, 70.0),
]


def _theta(azimuth: float, elevation: float) -> float:
    d = direction_from_angles(np.radians(azimuth), np.radians(elevation))
    return math.degrees(math.acos(d[0]))


VISIBLE = [(a, e) for a, e in DIRECTIONS if _theta(a, e) <= 95.0]


def test_directions_cover_the_edge():
    thetas = [_theta(a, e) for a, e in VISIBLE]
    assert max(thetas) >= 94.9 and sum(90.0 <= t <= 95.0 for t in thetas) >= 3


def test_atlas_lookup_reproduces_lens_directions(lens):
    """Inverting the atlas lookup gives back each pixel's lens direction (to 1e-5 rad)."""
    plan = plan_cube_atlas(lens, 192)
    assert [f.name for f in plan.faces] == ["+x", "+y", "-y", "+z", "-z"]  # no back face
    columns, rows = np.meshgrid(np.arange(lens.width), np.arange(lens.height))
    directions, inside = lens.unproject(columns, rows)
    lookup = plan.lookup
    assert np.array_equal(lookup[..., 2] > 0.5, inside)
    width, height = plan.size
    for slot, face in enumerate(plan.faces):
        mask = inside & (lookup[..., 3] == slot)
        x = lookup[mask, 0] * width - face.rect[0]
        y = lookup[mask, 1] * height - face.rect[1]
        left, right, bottom, top = face.window
        a = left + x / face.rect[2] * (right - left)
        b = bottom + y / face.rect[3] * (top - bottom)
        eye = np.stack([a, b, -np.ones_like(a)], axis=1)
        back = eye @ face.rotation  # eye -> camera (rotation is orthonormal)
        back /= np.linalg.norm(back, axis=1, keepdims=True)
        error = np.arccos(np.clip(np.sum(back * directions[mask], axis=1), -1, 1))
        assert error.max() < 1e-5
        # every lookup stays >= 2 texels inside its own region: bilinear never leaves the face
        assert x.min() >= 2 - 1e-3 and x.max() <= face.rect[2] - 2 + 1e-3
        assert y.min() >= 2 - 1e-3 and y.max() <= face.rect[3] - 2 + 1e-3


@pytest.mark.parametrize("fisheye_pass", ["gl", "cpu"])
def test_markers_land_where_the_lens_predicts(lens, tools, fisheye_pass):
    """A 2 deg bright blob at each direction: its centroid is within 0.5 px of lens.project
    (brief: 1 px; measured <= 0.1 px), also at theta = 90..95 deg, for both resampling paths."""
    batches = [
        tools.marker_batch(CAMERA, direction_from_angles(np.radians(a), np.radians(e)))
        for a, e in VISIBLE
    ]
    identity = np.array([0.0, 0.0, 0.0, 1.0])
    for (azimuth, elevation), batch in zip(VISIBLE, batches, strict=True):
        engine = tools.make_engine(lens, [batch], fisheye_pass=fisheye_pass)
        try:
            image, distance = engine.render(CAMERA, identity)
        finally:
            engine.release()
        column, row, inside = lens.project(
            direction_from_angles(np.radians(azimuth), np.radians(elevation))
        )
        assert inside
        got = tools.centroid(image)
        error = math.hypot(got[0] - float(column), got[1] - float(row))
        assert error < 0.5, (azimuth, elevation, got, (float(column), float(row)))
        assert image.max() >= 300  # clearly visible (the blob is only ~3 texels wide)
        assert abs(float(distance[round(got[1]), round(got[0])]) - 5.0) < 0.01


def test_outside_the_image_circle_is_black(lens, tools):
    """Everything is bright (sky = 1): inside the circle 1023, outside exactly 0; a marker
    beyond the field of view (theta = 100 deg) does not appear."""
    beyond = tools.marker_batch(CAMERA, direction_from_angles(np.radians(100.0), 0.0))
    engine = tools.make_engine(lens, [], sky_intensity=1.0)
    image, distance = engine.render(CAMERA, np.array([0.0, 0.0, 0.0, 1.0]))
    engine.release()
    columns, rows = np.meshgrid(np.arange(lens.width), np.arange(lens.height))
    _, inside = lens.unproject(columns, rows)
    assert np.all(image[inside] == 1023)
    assert np.all(image[~inside] == 0) and np.all(distance == 0)
    engine = tools.make_engine(lens, [beyond])
    image, _ = engine.render(CAMERA, np.array([0.0, 0.0, 0.0, 1.0]))
    engine.release()
    assert image.max() == 0


def test_up_left_marker_appears_up_left(lens, tools):
    """A marker up (+z) and left (+y) of the optical axis is above and left of the centre."""
    direction = np.array([1.0, 0.6, 0.5])
    engine = tools.make_engine(lens, [tools.marker_batch(CAMERA, direction)])
    image, _ = engine.render(CAMERA, np.array([0.0, 0.0, 0.0, 1.0]))
    engine.release()
    column, row = tools.centroid(image)
    cx, cy = lens.center_px
    assert column < cx - 50 and row < cy - 40


def test_pure_yaw_moves_content_by_the_yaw(lens, tools):
    """World marker at azimuth 50 deg, elevation 10 deg; the camera yawed by +30 deg sees it
    at camera azimuth 20 deg (and at 50 deg without the yaw)."""
    world_direction = direction_from_angles(np.radians(50.0), np.radians(10.0))
    engine = tools.make_engine(lens, [tools.marker_batch(CAMERA, world_direction)])
    try:
        for yaw_deg in (0.0, 30.0, -40.0):
            image, _ = engine.render(CAMERA, tools.yaw_quaternion(math.radians(yaw_deg)))
            expected = lens.project(
                direction_from_angles(np.radians(50.0 - yaw_deg), np.radians(10.0))
            )
            got = tools.centroid(image)
            assert math.hypot(got[0] - expected[0], got[1] - expected[1]) < 0.5, yaw_deg
    finally:
        engine.release()


def test_gl_and_cpu_fisheye_passes_agree(lens, tools):
    """Both resampling paths give the same image (to 1 unit of 10 bits) and distance."""
    from components.renderer.scene import SceneOptions, build_scene
    from components.renderer.textures import TextureCache
    from components.world.reader import parse_world

    world, _ = parse_world(
        {"room": {"size": [8, 8, 4]}, "cylinders": [{"center": [2, 0.5], "radius": 0.4}]}
    )
    scene = build_scene(world, SceneOptions(texels_per_m=32), TextureCache(None))
    from components.renderer.engine import EngineOptions, FisheyeEngine

    pose = (np.array([-1.0, 0.2, 0.4]), tools.yaw_quaternion(0.3))
    results = {}
    for mode in ("gl", "cpu"):
        engine = FisheyeEngine(lens, scene, EngineOptions(fisheye_pass=mode))
        results[mode] = engine.render(*pose)
        engine.release()
    difference = np.abs(results["gl"][0].astype(int) - results["cpu"][0].astype(int))
    assert difference.max() <= 1 and np.mean(difference > 0) < 0.05
    same_distance = np.isclose(results["gl"][1], results["cpu"][1], rtol=1e-5)
    assert np.mean(same_distance) > 0.999


def test_per_face_fallback_matches_instanced_drawing(lens, tools):
    """Without viewport arrays (one draw call per face) the image is the same (to float
    rounding: the shaders index the face matrix differently)."""
    from components.renderer.engine import EngineOptions, FisheyeEngine
    from components.renderer.scene import SceneOptions, build_scene
    from components.renderer.textures import TextureCache
    from components.world.reader import parse_world

    world, _ = parse_world(
        {"room": {"size": [6, 6, 3]}, "cylinders": [{"center": [1.5, -0.5], "radius": 0.3}]}
    )
    scene = build_scene(world, SceneOptions(texels_per_m=32), TextureCache(None))
    pose = (np.array([-1.0, 0.5, 0.5]), tools.yaw_quaternion(-0.4))
    images = []
    for arrays in (True, False):
        engine = FisheyeEngine(lens, scene, EngineOptions(viewport_arrays=arrays))
        assert engine.viewport_arrays is arrays  # llvmpipe has the extensions
        images.append(engine.render(*pose))
        engine.release()
    difference = np.abs(images[0][0].astype(int) - images[1][0].astype(int))
    assert difference.max() <= 1 and np.mean(difference > 0) < 0.002
    assert np.max(np.abs(images[0][1] - images[1][1])) < 1e-4
