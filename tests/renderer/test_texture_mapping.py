"""``world.texture.mapping: per_object`` (the paper's Panda3D ``scale = 0.05``: ~20 lattice cells
across each surface whatever its size) against the default ``world`` mapping (cells per metre):
cells are counted in the generated texture layers and, around two cylinders of radius 0.25 and
1 m, in rendered frames of both fisheye passes; the world mapping renders exactly as before;
per-object noise is deterministic, seamless and different on every object; bad values are
one-line problems."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.renderer.component import Renderer
from components.renderer.engine import quaternion_matrix
from components.renderer.scene import SceneOptions, build_scene
from components.renderer.textures import TextureCache, texels_per_cell
from components.sdk.protocol import set_up
from components.world import World
from components.world.reader import parse_world

#: mean-level crossings per lattice cell of one octave along a line (the README's 0.84 f)
CROSSINGS_PER_CELL = 0.84
CELLS = 20.0  # the default cells_per_object
HEIGHT = 10.0  # of the test cylinders [m], as in the paper's rooms
#: (centre, radius) of the two test cylinders, and a camera pose 0.55 / 1.5 m from each surface
CYLINDERS = (((0.8, 0.0), 0.25), ((0.0, 10.0), 1.0))
POSES = (
    np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0]),  # looking along +x at the thin one
    np.array([0.0, 7.5, 2.0, 0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]),  # +y
)


def _world(mapping: str | None, octaves: int = 1, seed: int = 3, **texture):
    """The two test cylinders on a plain ground under ``mapping`` (None: the key left out)."""
    fields = {"seed": seed, "octaves": octaves, **texture}
    if mapping is not None:
        fields["mapping"] = mapping
    data = {
        "cylinders": [{"center": list(c), "radius": r, "height": HEIGHT} for c, r in CYLINDERS],
        "texture": fields,
        "ground": {"texture": False},
    }
    world, problems = parse_world(data)
    assert not problems, problems
    return world


def _scene(world, **options):
    TextureCache._memory.clear()  # generate, do not reuse another test's texture
    return {
        b.name: b for b in build_scene(world, SceneOptions(**options), TextureCache(None)).batches
    }


def _cells_along_rows(layer: np.ndarray, periodic: bool) -> float:
    """Lattice cells per row of ``layer`` (rows, columns), from its mean-level crossings."""
    signs = np.sign(layer.astype(float) - layer.mean())
    changes = np.sum(signs[:, 1:] != signs[:, :-1], axis=1)
    if periodic:
        changes = changes + (signs[:, 0] != signs[:, -1])
    return float(np.mean(changes)) / CROSSINGS_PER_CELL


def _side(layer: np.ndarray, radius: float, height: float = HEIGHT) -> np.ndarray:
    """The side rows of a cylinder layer (v < h / (h + r); caps below the sky here)."""
    return layer[: int(layer.shape[0] * height / (height + radius))]


# --------------------------------------------------------------------------- texture layers
def test_cylinder_layers_carry_cells_per_object_around_whatever_the_radius():
    """One octave, so that crossings count cells. per_object: ~20 cells around both cylinders
    (measured 19.9 and 19.0) and ~20 up the 10 m side (20.4, 19.7); world: 2 cells/m x the
    circumference (3.1 and 12.6 expected, measured 2.9 and 13.2)."""
    per_object = _scene(_world("per_object"))["cylinders"].layers
    world = _scene(_world("world"))["cylinders"].layers
    for index, (_, radius) in enumerate(CYLINDERS):
        side = _side(per_object[index], radius)
        around = _cells_along_rows(side[::4], periodic=True)
        assert around == pytest.approx(CELLS, rel=0.15), (radius, around)
        up = _cells_along_rows(side[:, ::4].T, periodic=False)
        assert up == pytest.approx(CELLS, rel=0.15), (radius, up)
        metric = _cells_along_rows(_side(world[index], radius)[::4], periodic=True)
        assert metric == pytest.approx(2.0 * 2 * math.pi * radius, rel=0.2), (radius, metric)


def test_walls_floor_and_ceiling_carry_cells_per_object_along_each_side():
    """A 6 x 12 x 3 m room: each wall (6 or 12 m wide) and the floor and ceiling get their own
    layer with ~20 cells along u and along v (measured 18.8-20.8)."""
    world, problems = parse_world(
        {"room": {"size": [6, 12, 3]}, "texture": {"octaves": 1, "mapping": "per_object"}}
    )
    assert not problems
    batches = _scene(world)
    walls, planes = batches["walls"].layers, batches["floor_ceiling"].layers
    assert walls.shape[0] == 4 and planes.shape[0] == 2
    assert not batches["walls"].repeat_u  # each wall's texture ends at its corners
    for layer in [*walls, *planes]:
        along = _cells_along_rows(layer[::4], periodic=False)
        up = _cells_along_rows(layer[:, ::4].T, periodic=False)
        assert along == pytest.approx(CELLS, rel=0.15) and up == pytest.approx(CELLS, rel=0.15)
    # the world mapping: 2 cells/m, one strip along the 36 m perimeter
    world, _ = parse_world({"room": {"size": [6, 12, 3]}, "texture": {"octaves": 1}})
    strip = _scene(world)["walls"].layers[0]
    assert _cells_along_rows(strip[::4], periodic=True) == pytest.approx(72.0, rel=0.15)


def test_per_object_cylinders_are_seamless_around_and_over_the_rim_for_any_cell_count():
    """12.5 cells (not a whole number): the layer's last column continues into its first (the
    texture repeats around), and the side's last row into the cap's first."""
    world, _ = parse_world(
        {
            "cylinders": [{"center": [0, 0], "radius": 0.5, "height": 2.0}],
            "texture": {"octaves": 1, "mapping": "per_object", "cells_per_object": 12.5},
        }
    )
    layer = _scene(world)["cylinders"].layers[0].astype(float)
    step_u = np.mean(np.abs(np.diff(layer, axis=1)))
    assert np.mean(np.abs(layer[:, 0] - layer[:, -1])) < 2.0 * step_u
    side_rows = int(np.count_nonzero((np.arange(layer.shape[0]) + 0.5) / layer.shape[0] * 2.5 <= 2))
    side_step = np.mean(np.abs(np.diff(layer[:side_rows], axis=0)))
    assert np.mean(np.abs(layer[side_rows] - layer[side_rows - 1])) < 2.0 * side_step
    # a control: two unrelated columns differ by far more
    assert np.mean(np.abs(layer[:, 0] - layer[:, layer.shape[1] // 2])) > 5.0 * step_u
    assert _cells_along_rows(layer[:side_rows:4], periodic=True) == pytest.approx(12.5, rel=0.15)


def test_a_cylinder_cap_continues_the_side_cells_isotropically():
    """The cap (a polar band above the side in the layer: rows from the rim inwards) is the top
    disc of the side's virtual cylinder: ``cells`` around its rim and ``cells / (2 pi)`` from
    rim to centre. 60 cells, so that the disc holds enough of them to count (measured over
    seeds 1-5: 9.1-10.0 radially for 9.55, 55-62 around the rim)."""
    cells = 60.0
    world, _ = parse_world(
        {
            "cylinders": [{"center": [0, 0], "radius": 1.0, "height": 1.0}],
            "texture": {
                "seed": 3,
                "octaves": 1,
                "mapping": "per_object",
                "cells_per_object": cells,
            },
        }
    )
    layer = _scene(world)["cylinders"].layers[0]
    cap = layer[layer.shape[0] // 2 :]  # v from h to h + r: half the rows here
    radial = _cells_along_rows(cap[:, ::2].T, periodic=False)
    assert radial == pytest.approx(cells / (2 * math.pi), rel=0.15), radial
    rim = _cells_along_rows(cap[: len(cap) // 8], periodic=True)
    assert rim == pytest.approx(cells, rel=0.15), rim


def test_a_thin_cylinder_holds_every_octave():
    """4 octaves on the 0.25 m cylinder: 32 texels per cell around (4 per cycle of the finest
    octave, 8 cycles per cell: 160 cycles around), and the finest octave is really there: the
    layer's power at 120-200 cycles per turn is many times that of the 3-octave layer."""
    four = _scene(_world("per_object", octaves=4))["cylinders"].layers[0]
    three = _scene(_world("per_object", octaves=3))["cylinders"].layers[0]
    rows, columns = four.shape
    assert columns >= CELLS * texels_per_cell(4) == 640  # around
    assert rows * HEIGHT / (HEIGHT + 1.0) >= CELLS * texels_per_cell(4)  # up the side

    def band_power(layer: np.ndarray) -> float:
        spectrum = np.abs(np.fft.rfft(_side(layer, 0.25).astype(float), axis=1)) ** 2
        return float(spectrum[:, 120:200].mean())

    assert band_power(four) > 10.0 * band_power(three)


# --------------------------------------------------------------------------- rendered frames
def _side_pixels(distance, lens, pose, centre, radius) -> tuple[np.ndarray, np.ndarray]:
    """Which pixels of a frame see the side of the cylinder (``centre``, ``radius``): their
    surface point (``distance`` along the ray) lies on it; and each pixel's azimuth [rad] of
    that point around the axis, 0 facing the camera."""
    rows, columns = np.indices(distance.shape)
    directions, inside = lens.unproject(columns, rows)
    points = pose[:3] + (directions @ quaternion_matrix(pose[3:]).T) * distance[..., None]
    offset = points[..., :2] - np.asarray(centre)
    on_side = (
        inside
        & (distance > 0)
        & (np.abs(np.hypot(offset[..., 0], offset[..., 1]) - radius) < 0.005)
        & (points[..., 2] > 0.05)
        & (points[..., 2] < HEIGHT - 0.05)
    )
    facing = math.atan2(pose[1] - centre[1], pose[0] - centre[0])
    azimuth = np.angle(np.exp(1j * (np.arctan2(offset[..., 1], offset[..., 0]) - facing)))
    return on_side, azimuth


def _cells_around_in_frame(image, distance, lens, pose, centre, radius) -> float:
    """Lattice cells per turn around a cylinder, counted in a rendered frame: on the pixels
    that see its side within +-60 deg of the camera's azimuth, along each image row, mean-level
    crossings per radian of azimuth."""
    on_side, azimuth = _side_pixels(distance, lens, pose, centre, radius)
    chosen = on_side & (np.abs(azimuth) < math.radians(60))
    mean = image[chosen].mean()
    crossings, span = 0, 0.0
    for row in np.unique(np.nonzero(chosen)[0]):
        mask = chosen[row]
        order = np.argsort(azimuth[row][mask])
        angles, values = azimuth[row][mask][order], image[row][mask][order] - mean
        if len(angles) >= 8:
            crossings += int(np.sum(np.sign(values[1:]) != np.sign(values[:-1])))
            span += float(angles[-1] - angles[0])
    assert span > 20.0, span  # hundreds of rows crossed the side
    return crossings / span * 2 * math.pi / CROSSINGS_PER_CELL


def _render(world, fisheye_pass: str) -> tuple[list, object]:
    renderer = Renderer()
    set_up(renderer, {"texture_cache": "none", "fisheye_pass": fisheye_pass}, 0, 0, world)
    try:
        return [renderer.render(pose) for pose in POSES], renderer.lens
    finally:
        renderer.terminate()


def test_rendered_frames_show_cells_per_object_around_both_radii_on_both_fisheye_passes():
    """per_object: ~20 cells around the 0.25 m and the 1 m cylinder (measured 18.5 and 19.1,
    on the GL and the CPU pass alike; 17.5-20.7 over seeds 1-6); world: 2 cells/m x 2 pi r
    (measured 3.6 and 14.0 for 3.1 and 12.6)."""
    TextureCache._memory.clear()
    counts = {}
    frames = {}
    for mapping, fisheye_pass in (("per_object", "gl"), ("per_object", "cpu"), ("world", "cpu")):
        frames[mapping, fisheye_pass], lens = _render(_world(mapping), fisheye_pass)
        counts[mapping, fisheye_pass] = [
            _cells_around_in_frame(image, distance, lens, pose, centre, radius)
            for (image, distance), pose, (centre, radius) in zip(
                frames[mapping, fisheye_pass], POSES, CYLINDERS, strict=True
            )
        ]
    for fisheye_pass in ("gl", "cpu"):
        thin, thick = counts["per_object", fisheye_pass]
        assert thin == pytest.approx(CELLS, rel=0.2) and thick == pytest.approx(CELLS, rel=0.2)
    thin, thick = counts["world", "cpu"]
    assert thin == pytest.approx(2.0 * 2 * math.pi * 0.25, rel=0.3), counts
    assert thick == pytest.approx(2.0 * 2 * math.pi * 1.0, rel=0.3), counts
    for index, ((centre, radius), pose) in enumerate(zip(CYLINDERS, POSES, strict=True)):
        (gl, distance), (cpu, _) = (
            frames["per_object", "gl"][index],
            frames["per_object", "cpu"][index],
        )
        assert np.max(np.abs(gl.astype(int) - cpu.astype(int))) <= 1  # the same texture
        world = frames["world", "cpu"][index][0]
        side, _ = _side_pixels(distance, lens, pose, centre, radius)
        assert abs(np.corrcoef(cpu[side], world[side])[0, 1]) < 0.2  # and not the world one


def test_the_world_mapping_renders_as_before_and_ignores_cells_per_object():
    """mapping left out (the code before the option) and ``mapping: world`` with another
    cell count build the same scene and render the same pixels, bit for bit."""
    room = {"room": {"size": [14, 12, 6]}, "texture": {"seed": 7}}
    room["cylinders"] = [
        {"center": [2, 0], "radius": 0.25, "height": 2.0},
        {"center": [3, 2], "radius": 1.0, "height": 6.0},
    ]
    omitted, _ = parse_world(room)
    explicit, problems = parse_world(
        {**room, "texture": {"seed": 7, "mapping": "world", "cells_per_object": 7}}
    )
    assert not problems
    a, b = _scene(omitted, texels_per_m=32.0), _scene(explicit, texels_per_m=32.0)
    assert list(a) == list(b) == ["cylinders", "walls", "floor_ceiling"]
    for name in a:
        assert np.array_equal(a[name].layers, b[name].layers)
        assert np.array_equal(a[name].vertices, b[name].vertices)
    pose = np.array([0.0, 0.0, 3.0, 0.0, 0.259, 0.0, 0.966])  # down at the short cylinder's cap
    images = []
    for world in (omitted, explicit):
        renderer = Renderer()
        set_up(renderer, {"texture_cache": "none", "texels_per_m": 32.0}, 0, 0, world)
        images.append(renderer.render(pose)[0])
        renderer.terminate()
    assert np.array_equal(images[0], images[1]) and images[0].std() > 100


def test_per_object_noise_is_deterministic_and_each_object_its_own():
    """Same world and seed: the same layers and pixels (regenerated, not cached); two equal
    cylinders, the four walls and the floor and ceiling all differ; another seed changes all."""
    data = {
        "room": {"size": [10, 10, 4]},
        "cylinders": [
            {"center": [2, 0], "radius": 0.5, "height": 2.0},
            {"center": [-2, 0], "radius": 0.5, "height": 2.0},
        ],
        "texture": {"seed": 5, "octaves": 2, "mapping": "per_object"},
    }
    world, _ = parse_world(data)
    first, second = _scene(world, texels_per_m=16.0), _scene(world, texels_per_m=16.0)
    for name in first:
        assert np.array_equal(first[name].layers, second[name].layers)
    layers = [*first["cylinders"].layers, *first["walls"].layers, *first["floor_ceiling"].layers]
    for i in range(len(layers)):
        for j in range(i + 1, len(layers)):
            a, b = layers[i], layers[j]
            if a.shape == b.shape:
                assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.2, (i, j)
    other, _ = parse_world({**data, "texture": {"seed": 6, "octaves": 2, "mapping": "per_object"}})
    changed = _scene(other, texels_per_m=16.0)
    for name in first:
        assert not np.array_equal(first[name].layers, changed[name].layers)
    pose = np.array([0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 1.0])
    images = []
    for _ in range(2):
        TextureCache._memory.clear()
        renderer = Renderer()
        set_up(renderer, {"texture_cache": "none", "texels_per_m": 16.0}, 0, 0, world)
        images.append(renderer.render(pose)[0])
        renderer.terminate()
    assert np.array_equal(images[0], images[1]) and images[0].std() > 100


# --------------------------------------------------------------------------- schema
def test_mapping_fields_read_round_trip_and_bad_values_are_one_line_problems(tmp_path):
    world, problems = parse_world({"texture": {"mapping": "per_object", "cells_per_object": 12}})
    assert not problems
    assert world.texture.mapping == "per_object" and world.texture.cells_per_object == 12.0
    assert World.from_dict(world.to_dict()) == world
    plain, _ = parse_world({"texture": {"seed": 1}})  # defaults: the dict it had before
    assert set(plain.to_dict()["texture"]) == {"frequency", "octaves", "seed", "contrast"}
    assert (plain.texture.mapping, plain.texture.cells_per_object) == ("world", 20.0)

    cases = {
        0: "world.texture.cells_per_object: must be > 0, got 0",
        -2.5: "world.texture.cells_per_object: must be > 0, got -2.5",
        "many": "world.texture.cells_per_object: must be a number, got 'many'",
        True: "world.texture.cells_per_object: must be a number, got True",
    }
    for value, start in cases.items():
        _, problems = parse_world({"texture": {"cells_per_object": value}}, file="s.yaml")
        assert len(problems) == 1 and problems[0].line().startswith(f"s.yaml: {start} (fix: ")
    for value in ("uv", "World", 3, None):
        _, problems = parse_world({"texture": {"mapping": value}}, file="s.yaml")
        assert [p.field for p in problems] == ["world.texture.mapping"], value
        assert "must be one of world, per_object" in problems[0].line()
        assert "\n" not in problems[0].line() and "(fix: " in problems[0].line()
    # meshes are always mapped in world units: a mesh texture has no mapping
    mesh = tmp_path / "m.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    _, problems = parse_world({"meshes": [{"path": str(mesh), "texture": {"mapping": "world"}}]})
    assert [p.line() for p in problems][0].startswith(
        "world.meshes[0].texture.mapping: unknown field"
    )


def test_hector_validate_names_the_file_the_field_and_a_fix(hector, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(
        "world: {texture: {mapping: uv, cells_per_object: 0}}\n"
        "components:\n  a: {component: counter}\n"
    )
    done = hector("validate", str(path))
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    lines = sorted(done.stderr.strip().splitlines())
    assert len(lines) == 2, lines
    assert lines[0].startswith(f"{path}: world.texture.cells_per_object: must be > 0, got 0")
    assert lines[1].startswith(f"{path}: world.texture.mapping: must be one of world, per_object")
    assert all("(fix: " in line for line in lines)
