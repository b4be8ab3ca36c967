"""A mesh's own texture (``meshes[i].texture``, e.g. bark on tree trunks): the vertical grain is
measured (autocorrelation lengths) in the tile and in a rendered image; without an override
meshes keep the world texture's tile; the schema's problems are one line each."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.renderer.component import Renderer
from components.renderer.scene import SceneOptions, build_scene, grained_tile
from components.renderer.textures import NoiseSpec, TextureCache, periodic_tile, tile_cells
from components.sdk.protocol import set_up
from components.world import MeshTexture, World
from components.world.reader import parse_world

FAST = {"texels_per_m": 32.0, "texture_cache": "none"}


def _first_below(correlation: np.ndarray, level: float = math.exp(-1)) -> float:
    """The first lag (linearly interpolated, in samples) where ``correlation`` drops below
    ``level`` (correlation[0] = 1)."""
    below = np.nonzero(correlation < level)[0]
    assert len(below), "correlation never drops below 1/e"
    k = int(below[0])
    return k - 1 + (correlation[k - 1] - level) / (correlation[k - 1] - correlation[k])


def periodic_lengths(tile: np.ndarray) -> tuple[float, float]:
    """1/e autocorrelation lengths [texels] of a periodic tile along columns (u) and rows (v)."""
    centred = tile.astype(float) - tile.mean()
    spectrum = np.abs(np.fft.fft2(centred)) ** 2
    correlation = np.real(np.fft.ifft2(spectrum))
    correlation /= correlation[0, 0]
    return _first_below(correlation[0, :]), _first_below(correlation[:, 0])


def patch_lengths(patch: np.ndarray, max_lag: int = 50) -> tuple[float, float]:
    """1/e autocorrelation lengths [px] of an image patch along columns and rows."""
    patch = patch.astype(float)

    def along(axis: int) -> np.ndarray:
        values = [1.0]
        for lag in range(1, max_lag):
            a = np.take(patch, range(patch.shape[axis] - lag), axis=axis).ravel()
            b = np.take(patch, range(lag, patch.shape[axis]), axis=axis).ravel()
            values.append(float(np.corrcoef(a, b)[0, 1]))
        return np.array(values)

    return _first_below(along(1)), _first_below(along(0))


def test_grained_tile_is_longer_vertically_by_the_stretch():
    period, size = 16.0, 512
    cache = TextureCache(None)
    lengths = {}
    for stretch in (1.0, 4.0):
        texture = MeshTexture(frequency=2.0, octaves=4, seed=11, vertical_stretch=stretch)
        tile, cells = grained_tile(texture, period, size, cache)
        assert tile.shape == (size, size) and tile.dtype == np.uint16
        assert cells == (32, round(32 / stretch))
        lengths[stretch] = periodic_lengths(tile)
    across, along = lengths[4.0]
    assert 3.0 < along / across < 5.0, lengths  # measured 3.7 (8.8 and 32.6 texels)
    assert 0.8 < lengths[1.0][1] / lengths[1.0][0] < 1.25, lengths  # measured 0.95
    # the grain does not change the texture across it
    assert lengths[4.0][0] == pytest.approx(lengths[1.0][0], rel=0.2), lengths
    # intensity statistics as every other texture: mean grey, std 0.2 of full scale
    assert np.mean(tile) / 65535 == pytest.approx(0.5, abs=0.01)
    assert np.std(tile) / 65535 == pytest.approx(0.2, abs=0.01)


def test_stretch_one_with_the_world_values_is_the_world_tile():
    spec = NoiseSpec(frequency=2.0, octaves=4, seed=7)
    cells = tile_cells(spec)
    texture = MeshTexture(frequency=2.0, octaves=4, seed=7, vertical_stretch=1.0)
    tile, _ = grained_tile(texture, cells / spec.frequency, 256, TextureCache(None))
    assert np.array_equal(tile, periodic_tile(spec, 256, cells))


def _slab_world(tmp_path, texture: dict | None):
    """A 0.2 x 8 x 8 m slab whose face x = 4 (normal -x: the u = y, v = z projection) fills
    the image centre of a camera at (0, 0, 4) looking along +x."""
    trimesh = pytest.importorskip("trimesh")
    path = tmp_path / "slab.obj"
    trimesh.creation.box(extents=(0.2, 8.0, 8.0)).export(path)
    mesh = {"path": str(path), "position": [4.1, 0.0, 4.0]}
    if texture is not None:
        mesh["texture"] = texture
    world, problems = parse_world(
        {"meshes": [mesh], "texture": {"seed": 5}, "ground": {"texture": False}}
    )
    assert not problems, problems
    return world


def _render_centre(world) -> np.ndarray:
    renderer = Renderer()
    set_up(renderer, FAST, 0, 0, world)
    try:
        image, distance = renderer.render(np.array([0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 1.0]))
        cx, cy = (int(round(c)) for c in renderer.lens.center_px)
    finally:
        renderer.terminate()
    assert distance[cy, cx] == pytest.approx(4.0, abs=0.01)
    return image[cy - 60 : cy + 60, cx - 60 : cx + 60]  # +-0.45 rad, +-1.9 m on the slab


def test_rendered_bark_grain_is_vertical(tmp_path):
    """The same slab with the world texture and with ``vertical_stretch: 4``: the rendered
    texture's autocorrelation length is several times longer vertically, and ~equal without."""
    plain = _render_centre(_slab_world(tmp_path, None))
    bark = _render_centre(_slab_world(tmp_path, {"vertical_stretch": 4.0}))
    plain_h, plain_v = patch_lengths(plain)
    bark_h, bark_v = patch_lengths(bark)
    assert 0.7 < plain_v / plain_h < 1.5, (plain_h, plain_v)  # measured 1.2 (8.6, 10.2 px)
    assert bark_v / bark_h > 2.5, (bark_h, bark_v)  # measured 5.8 (7.9, 45.4 px)
    assert bark.std() > 100 and plain.std() > 100  # textured, ~0.2 x 1023 counts


def test_meshes_without_a_texture_keep_the_world_tile_and_all_share_its_period(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    path = tmp_path / "cube.obj"
    trimesh.creation.box(extents=(1.0, 1.0, 1.0)).export(path)
    options, cache = SceneOptions(texels_per_m=32.0), TextureCache(None)
    plain = {"path": str(path), "position": [3, 0, 0.5]}
    bark = {**plain, "position": [5, 0, 0.5], "texture": {"seed": 3, "vertical_stretch": 4}}
    world, _ = parse_world({"meshes": [bark, plain], "texture": {"seed": 7}})
    batches = [b for b in build_scene(world, options, cache).batches if b.kind == "triplanar"]
    assert [b.name for b in batches] == ["meshes", "meshes_1"]  # the world texture's first
    spec = NoiseSpec(frequency=2.0, octaves=4, seed=7)
    assert np.array_equal(batches[0].layers[0], periodic_tile(spec, 512, tile_cells(spec)))
    assert batches[0].period_m == batches[1].period_m == 16.0  # one period per shader program
    assert not np.array_equal(batches[0].layers, batches[1].layers)
    assert all(len(b.vertices) == 36 for b in batches)  # 12 triangles each


def test_mesh_texture_schema(tmp_path):
    path = tmp_path / "m.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    world, problems = parse_world(
        {
            "meshes": [{"path": str(path), "texture": {"seed": 3, "vertical_stretch": 4}}],
            "texture": {"frequency": 3.0, "octaves": 3, "contrast": 0.8},
        }
    )
    assert not problems
    # the fields left out are the world texture's
    assert world.meshes[0].texture == MeshTexture(3.0, 3, 3, 0.8, 4.0)
    assert World.from_dict(world.to_dict()) == world
    # no override: no texture key, the dict is what it was before overrides existed
    plain, _ = parse_world({"meshes": [{"path": str(path)}]})
    assert plain.meshes[0].texture is None and "texture" not in plain.to_dict()["meshes"][0]

    bad = {
        "vertical_stretch": 0,
        "octaves": 9,
        "seed": 1.5,
        "frequency": "high",
        "grain": 1,
    }
    _, problems = parse_world({"meshes": [{"path": str(path), "texture": bad}]})
    lines = sorted(p.line() for p in problems)
    assert len(lines) == 5 and all("\n" not in line for line in lines)
    assert any(
        line.startswith("world.meshes[0].texture.vertical_stretch: must be > 0") for line in lines
    )
    assert any(line.startswith("world.meshes[0].texture.octaves: must be an") for line in lines)
    assert any(line.startswith("world.meshes[0].texture.seed: must be an") for line in lines)
    assert any(line.startswith("world.meshes[0].texture.frequency: must be a") for line in lines)
    assert any(line.startswith("world.meshes[0].texture.grain: unknown field") for line in lines)
    _, problems = parse_world(
        {"meshes": [{"path": str(path), "texture": {"vertical_stretch": 100}}]}
    )
    assert [p.line() for p in problems] == [
        "world.meshes[0].texture.vertical_stretch: must be in 1/64..64, got 100.0"
        " (fix: e.g. 4 for a vertical grain)"
    ]
    _, problems = parse_world({"texture": {"vertical_stretch": 4}})  # meshes only
    assert [p.field for p in problems] == ["world.texture.vertical_stretch"]
