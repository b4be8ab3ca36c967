"""The Renderer component on real worlds: description, parameters, distances, determinism,
orientation, meshes, the bare ground, and a missing GL stack."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.lens import direction_from_angles
from components.renderer.component import Renderer
from components.renderer.engine import GLUnavailableError
from components.sdk.protocol import Causality, set_up
from components.world.reader import parse_world

FAST = {"texels_per_m": 32.0, "texture_cache": "none"}


def _world(data: dict):
    world, problems = parse_world(data)
    assert not problems, problems
    return world


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    return np.array([x, y, z, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def room_renderer_world():
    """8 x 6 x 3 m room centred at the origin, one cylinder r = 0.5, h = 2 at (2, 0)."""
    return _world(
        {
            "room": {"size": [8, 6, 3]},
            "cylinders": [{"center": [2.0, 0.0], "radius": 0.5, "height": 2.0}],
        }
    )


@pytest.fixture(scope="module")
def room_renderer():
    renderer = Renderer()
    set_up(renderer, FAST, seed=0, start_ns=0, world=room_renderer_world())
    yield renderer
    renderer.terminate()


def test_description_follows_parameters():
    description = Renderer.describe({"width": 320, "height": 240})
    assert description.period_ns == 50_000_000 and description.feedthrough
    outputs = description.outputs
    assert outputs["image"].shape == (240, 320) and outputs["image"].dtype == "uint16"
    assert outputs["distance"].shape == (240, 320) and outputs["distance"].dtype == "float32"
    assert outputs["image"].kind == "image" and outputs["distance"].kind == "image"
    pose = description.inputs["camera_pose"]
    assert pose.kind == "pose" and pose.shape == (7,) and pose.causality is Causality.INPUT
    defaults = {name: v.start for name, v in description.parameters.items()}
    assert defaults["width"] == 400 and defaults["height"] == 400 and defaults["fov_deg"] == 192


def test_bad_parameters_give_one_clear_error():
    renderer = Renderer()
    with pytest.raises(ValueError) as error:
        set_up(renderer, {"fov_deg": 400.0, "cube_face_px": 4, "fisheye_pass": "magic"}, 0, 0)
    message = str(error.value)
    assert "fov_deg" in message and "cube_face_px" in message and "fisheye_pass" in message
    with pytest.raises(ValueError, match="unknown parameter 'colour'"):
        set_up(renderer, {"colour": 1}, 0, 0)
    with pytest.raises(ValueError, match="width"):
        Renderer.describe({"width": 3.5})
    assert renderer.engine is None


def test_missing_gl_stack_names_what_to_install():
    renderer = Renderer()
    with pytest.raises(GLUnavailableError) as error:
        set_up(renderer, {**FAST, "libegl": "libEGL-does-not-exist.so.1"}, 0, 0)
    message = str(error.value)
    assert "libegl1" in message and "libgl1-mesa-dri" in message and "libgbm1" in message


def test_distance_to_a_known_wall_and_cylinder(room_renderer):
    """Camera at (-1, 0, 1) facing -x: the wall x = -4 is 3 m ahead; every wall pixel's distance
    is 3 / cos(angle off the wall normal). Facing +x: the cylinder surface is 2.5 m ahead."""
    lens = room_renderer.lens
    columns, rows = np.meshgrid(np.arange(lens.width), np.arange(lens.height))
    directions, inside = lens.unproject(columns, rows)

    image, distance = room_renderer.render(_pose(-1.0, 0.0, 1.0, yaw=math.pi))
    cx, cy = (int(round(c)) for c in lens.center_px)
    assert distance[cy, cx] == pytest.approx(3.0, abs=0.01)
    expected = 3.0 / np.maximum(directions[..., 0], 1e-9)
    # pixels that see the wall: ray reaches x = -4 before the side walls, floor and ceiling
    hit = directions * expected[..., None]
    on_wall = inside & (directions[..., 0] > 0.2)
    on_wall &= (np.abs(hit[..., 1]) < 2.9) & (hit[..., 2] > -0.9) & (hit[..., 2] < 1.9)
    assert on_wall.sum() > 10_000
    relative = np.abs(distance[on_wall] - expected[on_wall]) / expected[on_wall]
    assert np.percentile(relative, 99) < 0.01  # nearest-texel sampling: < 1 % at 99 %
    assert np.all(distance[~inside] == 0) and np.all(image[~inside] == 0)

    _, distance = room_renderer.render(_pose(-1.0, 0.0, 1.0))
    assert distance[cy, cx] == pytest.approx(2.5, abs=0.01)


def test_same_pose_gives_identical_images(room_renderer):
    pose = _pose(-0.7, 0.3, 0.4, yaw=0.2)
    first = room_renderer.render(pose)
    room_renderer.render(_pose(1.0, -1.0, 2.0, yaw=2.0))  # something else in between
    second = room_renderer.render(pose)
    assert np.array_equal(first[0], second[0]) and np.array_equal(first[1], second[1])
    assert first[0].std() > 50  # a textured view, not a blank one
    other = Renderer()  # a fresh instance (textures regenerated) renders the same bytes
    set_up(other, FAST, seed=0, start_ns=0, world=room_renderer_world())
    try:
        third = other.render(pose)
    finally:
        other.terminate()
    assert np.array_equal(first[0], third[0]) and np.array_equal(first[1], third[1])


def test_a_step_in_two_halves_gives_the_steps_bytes(room_renderer):
    """step_async hands the frame to the driver and its finisher reads it back: the same bytes
    as step, with other work between the halves; one open frame at a time."""
    pose = _pose(-0.4, -0.2, 0.4, yaw=-0.3)
    whole = room_renderer.step(0, 50_000_000, {"camera_pose": pose})
    finish = room_renderer.step_async(0, 50_000_000, {"camera_pose": pose})
    np.linalg.svd(np.random.default_rng(0).normal(size=(200, 200)))  # the caller goes on
    with pytest.raises(RuntimeError, match="not finished yet"):
        room_renderer.step_async(0, 50_000_000, {"camera_pose": _pose(0.0, 0.0, 0.4)})
    halves = finish()
    assert np.array_equal(whole["image"], halves["image"])
    assert np.array_equal(whole["distance"], halves["distance"])
    with pytest.raises(RuntimeError, match="finished already"):
        finish()
    with pytest.raises(ValueError, match="7 finite numbers"):  # checked when the step starts
        room_renderer.step_async(0, 50_000_000, {"camera_pose": np.full(7, np.nan)})
    assert np.array_equal(room_renderer.render(pose)[0], whole["image"])  # still usable


def test_left_is_left_and_up_is_up(room_renderer):
    """From (-1, 0, 1) facing -y (yaw -90 deg) the cylinder at (2, 0) is to the left (+x is the
    camera's left): it is nearer than the walls in the left half. Floor (1 m below) is nearer
    than the ceiling (2 m above): the bottom of the image sees smaller distances."""
    lens = room_renderer.lens
    _, distance = room_renderer.render(_pose(-1.0, 0.0, 1.0, yaw=-math.pi / 2))
    column, row, _ = lens.project(direction_from_angles(math.radians(90.0), math.radians(0.0)))
    assert float(column) < 30  # azimuth +90 deg (left) lies near the left border
    near = distance[int(row) - 10 : int(row) + 10, : lens.width // 2]
    assert np.min(near[near > 0]) == pytest.approx(2.5, abs=0.05)  # cylinder: 3 m - r
    cx, cy = (int(round(c)) for c in lens.center_px)
    up = distance[cy - 150 : cy - 100, cx - 10 : cx + 10].mean()
    down = distance[cy + 100 : cy + 150, cx - 10 : cx + 10].mean()
    assert down < up


def test_renders_a_mesh_from_an_obj_file(tmp_path):
    """A 1 m cube written as OBJ, 3 m ahead of the camera: visible, textured, at its distance."""
    obj = tmp_path / "cube.obj"
    corners = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = [f"v {x} {y} {z}" for x, y, z in corners] + [
        f"f {' '.join(map(str, f))}" for f in faces
    ]
    obj.write_text("\n".join(lines) + "\n")
    world = _world({"meshes": [{"path": str(obj), "position": [2.5, -0.5, 0.5], "scale": 1.0}]})
    renderer = Renderer()
    set_up(renderer, FAST, 0, 0, world)
    try:
        image, distance = renderer.render(_pose(-0.5, 0.0, 1.0))
        cx, cy = (int(round(c)) for c in renderer.lens.center_px)
    finally:
        renderer.terminate()
    assert distance[cy, cx] == pytest.approx(3.0, abs=0.01)  # front face at x = 2.5
    patch = image[cy - 15 : cy + 15, cx - 15 : cx + 15].astype(float)
    assert patch.std() > 20  # textured (triplanar Perlin), not flat


def test_no_world_renders_a_textured_ground_under_a_plain_sky():
    renderer = Renderer()
    set_up(renderer, {**FAST, "sky_intensity": 0.25}, 0, 0, world=None)
    try:
        image, distance = renderer.render(_pose(0.0, 0.0, 0.5))
    finally:
        renderer.terminate()
    sky = image[20:150, 150:250]
    ground = image[260:380, 150:250]
    assert np.all(sky == round(0.25 * 1023)) and np.all(distance[20:150, 150:250] == 0)
    assert ground.std() > 20 and np.all(distance[260:380, 150:250] > 0)


def test_every_surface_shows_the_solid_noise_at_its_world_point():
    """With a smooth texture (0.5 cells/m, 1 octave) the rendered intensity at each pixel equals
    the solid noise field evaluated at the 3-D point that pixel sees (point = camera + distance
    * ray): texture coordinates are metric and consistent on walls, floor, ceiling and the
    ray-cast cylinder (side and cap)."""
    from components.renderer.textures import NoiseSpec, solid_noise
    from components.world import quaternion_matrix

    world = _world(
        {
            "room": {"size": [8, 6, 3]},
            "cylinders": [{"center": [1.5, 0.8], "radius": 0.6, "height": 1.0}],
            "texture": {"frequency": 0.5, "octaves": 1, "seed": 4},
        }
    )
    renderer = Renderer()
    set_up(renderer, FAST, 0, 0, world)
    pose = np.array([-1.0, -0.5, 1.6, 0.0, 0.0, 0.0, 1.0])
    pitch_down = np.array([0.0, math.sin(0.25), 0.0, math.cos(0.25)])  # 28.6 deg down
    pose[3:] = pitch_down
    try:
        image, distance = renderer.render(pose)
        lens = renderer.lens
    finally:
        renderer.terminate()
    columns, rows = np.meshgrid(np.arange(lens.width), np.arange(lens.height))
    directions, inside = lens.unproject(columns, rows)
    world_rays = directions @ quaternion_matrix(pose[3:]).T
    points = pose[:3] + world_rays * distance[..., None]
    expected = solid_noise(points, NoiseSpec(0.5, 1, 4), octaves=1).astype(float) / 65535 * 1023
    error = np.abs(image.astype(float) - expected)[inside & (distance > 0)]
    assert np.median(error) < 2.0 and np.percentile(error, 95) < 8.0, np.percentile(error, 95)
    # the cylinder's side and cap are among the checked pixels
    on_cylinder = np.hypot(points[..., 0] - 1.5, points[..., 1] - 0.8) < 0.61
    on_cap = on_cylinder & (np.abs(points[..., 2] - 1.0) < 0.01)
    assert (on_cylinder & inside).sum() > 2000 and (on_cap & inside).sum() > 300
    assert np.percentile(np.abs(image - expected)[on_cylinder & inside], 90) < 8.0
