"""Noise textures: the frequency is in cycles per metre on every surface; tiles are seamless;
the cache returns what was generated."""

from __future__ import annotations

import math

import numpy as np

from components.renderer.scene import SceneOptions, build_scene
from components.renderer.textures import NoiseSpec, TextureCache, periodic_tile, solid_noise
from components.world.reader import parse_world


def _crossings_per_metre(values: np.ndarray, length_m: float) -> float:
    """Mean-level crossings per metre along the last axis (a frequency measure)."""
    centred = values.astype(float) - values.mean()
    crossings = np.sum(np.diff(np.sign(centred), axis=-1) != 0)
    return crossings / (length_m * int(np.prod(values.shape[:-1])))


def test_solid_noise_frequency_scales_with_cycles_per_metre():
    """Along 40 random straight lines (200 m each) through the solid field."""
    rng = np.random.default_rng(3)
    directions = rng.normal(size=(40, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    origins = rng.uniform(-50, 50, size=(40, 3))
    s = np.linspace(0.0, 200.0, 20_000)
    points = origins[:, None, :] + s[None, :, None] * directions[:, None, :]
    rates = {}
    for frequency in (1.0, 2.0, 4.0):
        values = solid_noise(points, NoiseSpec(frequency=frequency, octaves=1), octaves=1)
        rates[frequency] = _crossings_per_metre(values, 200.0)
    # `frequency` = lattice cells per metre; gradient noise crosses its mean about once per
    # cell along a random line; the README states this convention
    assert 0.7 < rates[2.0] / 2.0 < 1.2, rates  # measured 0.84
    assert abs(rates[2.0] / rates[1.0] - 2.0) < 0.2, rates
    assert abs(rates[4.0] / rates[2.0] - 2.0) < 0.2, rates


def test_walls_and_cylinders_carry_the_same_frequency_per_metre():
    """Texture rows of the wall strip (u = perimeter) and of a cylinder side (u = 2 pi r)
    cross their mean equally often per metre of surface."""
    world, _ = parse_world(
        {
            "room": {"size": [12, 12, 4]},
            "cylinders": [{"center": [0, 0], "radius": 1.0, "height": 4.0}],
            "texture": {"frequency": 2.0, "octaves": 1},
        }
    )
    scene = build_scene(world, SceneOptions(texels_per_m=64), TextureCache(None))
    batches = {b.name: b for b in scene.batches}
    walls = batches["walls"].layers[0]
    wall_rate = _crossings_per_metre(walls[::8], 48.0)
    cylinder = batches["cylinders"].layers[0]
    side_rows = cylinder[: int(cylinder.shape[0] * 4.0 / 5.0) : 8]  # v < h / (h + r)
    cylinder_rate = _crossings_per_metre(side_rows, 2 * math.pi * 1.0)
    assert abs(cylinder_rate / wall_rate - 1.0) < 0.2, (cylinder_rate, wall_rate)
    # the strip closes on itself: first and last column are neighbours on the wall
    step = np.mean(np.abs(np.diff(walls.astype(float), axis=1)))
    wrap = np.mean(np.abs(walls[:, 0].astype(float) - walls[:, -1].astype(float)))
    assert wrap < 2.0 * step


def test_periodic_tile_is_seamless_and_seeded():
    spec = NoiseSpec(frequency=2.0, octaves=3, seed=7)
    tile = periodic_tile(spec, 256, cells=8).astype(float)
    step = np.mean(np.abs(np.diff(tile, axis=1)))
    assert np.mean(np.abs(tile[:, 0] - tile[:, -1])) < 2.0 * step
    assert np.mean(np.abs(tile[0, :] - tile[-1, :])) < 2.0 * step
    assert abs(tile.mean() / 65535 - 0.5) < 0.02 and 0.15 < tile.std() / 65535 < 0.25
    assert np.array_equal(tile, periodic_tile(spec, 256, cells=8))
    assert not np.array_equal(tile, periodic_tile(NoiseSpec(2.0, 3, seed=8), 256, cells=8))


def test_disk_cache_round_trip(tmp_path):
    calls = []

    def make() -> np.ndarray:
        calls.append(1)
        return np.arange(12, dtype=np.uint16).reshape(3, 4)

    recipe = ("test", str(tmp_path))
    first = TextureCache(tmp_path).get(recipe, make)
    TextureCache._memory.clear()
    second = TextureCache(tmp_path).get(recipe, make)
    assert len(calls) == 1 and np.array_equal(first, second)
    assert len(list(tmp_path.glob("*.npy"))) == 1
