"""Seeded Perlin-noise textures whose spatial frequency is given in cycles per metre.

Two generators, both gradient ("improved Perlin") noise summed over octaves (fBm, lacunarity 2,
gain 0.5):

* :func:`solid_noise` (pyfastnoiselite, 3-D Perlin fBm): one solid noise field over the world,
  sampled at the world positions of a surface's texels. Used for every surface with a finite,
  metric parameterisation (room walls, floor, ceiling, cylinder sides and caps). Neighbouring
  surfaces meet without seams (the same field is sampled at the shared edge) and the frequency on
  the surface is exactly the field's frequency.
* :func:`periodic_tile` (vnoise, tileable 3-D Perlin sliced at a constant height): a square tile
  whose noise repeats with a whole number of lattice cells. Used where a surface is unbounded (the
  ground when there is no room) or has no parameterisation (triangle meshes, mapped triplanarly).

With ``world.texture.mapping: per_object`` each room surface and cylinder has its own noise instead
(:func:`object_noise`): the same 3-D fBm, seeded per object (:func:`object_seed`), sampled at the
surface's texels laid out in *lattice units* (1 = one lattice cell) rather than metres, so a
surface carries a given number of cells whatever its size, as a Panda3D texture mapped 0..1 over
it does.

The base lattice frequency ``frequency`` [cycles/m] is the number of noise lattice cells per metre
of surface. Octave ``k`` has frequency ``frequency * 2**k``. Octaves finer than a quarter of the
texel density [texels/m] cannot be represented in the texture and are dropped (see
:func:`resolved_octaves`).

Intensities are ``clip(0.5 + 0.2 * contrast * n / std(n), 0, 1)`` (mean grey 0.5, standard
deviation 0.2 at contrast 1), stored as uint16 (0..65535) for a 16-bit normalised GL texture.
Results are cached in memory and, unless disabled, as ``.npy`` files on disk.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: bump when the generated pixels change, so stale disk caches are not reused.
GENERATOR_VERSION = 1
#: standard deviation of the intensity at contrast 1 (fraction of full scale).
INTENSITY_STD = 0.2
#: a texture must hold at least this many texels per cycle of its finest octave.
TEXELS_PER_CYCLE = 4.0


@dataclass(frozen=True)
class NoiseSpec:
    """What the noise looks like (mirrors :class:`components.world.Texture`).

    ``frequency`` [cycles/m] of the base octave, ``octaves`` >= 1, integer ``seed``,
    ``contrast`` (1 = intensity standard deviation :data:`INTENSITY_STD`).
    """

    frequency: float = 2.0
    octaves: int = 4
    seed: int = 0
    contrast: float = 1.0

    @classmethod
    def from_world_texture(cls, texture) -> NoiseSpec:
        return cls(
            frequency=float(texture.frequency),
            octaves=int(texture.octaves),
            seed=int(texture.seed),
            contrast=float(texture.contrast),
        )


def resolved_octaves(spec: NoiseSpec, texels_per_m: float) -> int:
    """How many of ``spec.octaves`` fit a texture of ``texels_per_m`` (at least 1)."""
    finest_allowed = texels_per_m / TEXELS_PER_CYCLE
    count = 1
    while count < spec.octaves and spec.frequency * 2.0**count <= finest_allowed:
        count += 1
    return count


def texels_per_cell(octaves: int) -> float:
    """Texels per base lattice cell that hold ``octaves`` octaves (:data:`TEXELS_PER_CYCLE` per
    cycle of the finest): 32 for 4 octaves."""
    return TEXELS_PER_CYCLE * 2.0 ** (int(octaves) - 1)


def _intensity(noise: np.ndarray, std: float, contrast: float) -> np.ndarray:
    """Noise values -> uint16 intensities (0.5 mean, INTENSITY_STD * contrast deviation)."""
    value = 0.5 + INTENSITY_STD * contrast * (noise / std)
    return np.round(np.clip(value, 0.0, 1.0) * 65535.0).astype(np.uint16)


def _fnl(seed: int, frequency: float, octaves: int):
    from pyfastnoiselite.pyfastnoiselite import FastNoiseLite, FractalType, NoiseType

    generator = FastNoiseLite(int(seed) & 0x7FFFFFFF)
    generator.noise_type = NoiseType.NoiseType_Perlin
    generator.fractal_type = FractalType.FractalType_FBm
    generator.fractal_octaves = int(octaves)
    generator.fractal_lacunarity = 2.0
    generator.fractal_gain = 0.5
    generator.frequency = float(frequency)
    return generator


@functools.lru_cache(maxsize=32)
def _solid_reference_std(octaves: int) -> float:
    """Standard deviation of the 3-D fBm field with ``octaves`` octaves (estimated once)."""
    rng = np.random.default_rng(12345)
    points = rng.uniform(-200.0, 200.0, size=(3, 400_000)).astype(np.float32)
    return float(np.std(_fnl(1, 1.0, octaves).gen_from_coords(points)))


def solid_noise(points: np.ndarray, spec: NoiseSpec, octaves: int) -> np.ndarray:
    """Intensities (uint16, shape ``points.shape[:-1]``) of the solid noise field at world
    points ``(..., 3)`` [m]."""
    flat = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3).T)
    noise = _fnl(spec.seed, spec.frequency, octaves).gen_from_coords(flat)
    intensity = _intensity(np.asarray(noise), _solid_reference_std(octaves), spec.contrast)
    return intensity.reshape(np.asarray(points).shape[:-1])


#: what kind of surface an object is, for :func:`object_seed` (codes are part of the seeds)
OBJECT_KINDS = {"cylinder": 0, "wall": 1, "floor": 2, "ceiling": 3}


def object_seed(seed: int, kind: str, index: int) -> int:
    """The noise seed (0 .. 2**31 - 1) of object ``index`` of ``kind`` (a key of
    :data:`OBJECT_KINDS`) under the world texture's ``seed``: deterministic, and different
    objects get unrelated seeds (numpy ``SeedSequence`` of the three numbers)."""
    entropy = [int(seed), OBJECT_KINDS[kind], int(index)]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0]) & 0x7FFFFFFF


def object_noise(local: np.ndarray, spec: NoiseSpec, octaves: int, seed: int) -> np.ndarray:
    """Intensities (uint16, shape ``local.shape[:-1]``) of one object's own noise at points
    ``local`` (..., 3) given in lattice units of the object (1 = one base lattice cell).

    The points are moved by a rigid motion drawn from ``seed`` (a random rotation and an offset
    of up to 64 cells, as Panda3D's PerlinNoise2 rotates and shifts its lattice) and sampled in
    the solid fBm field of 1 cell per unit seeded with ``seed``: so a plane or a cylinder laid out
    in lattice units cuts the lattice at no special angle or height, and distances (hence cell
    counts) are kept. ``spec.frequency`` is not used; ``spec.contrast`` is."""
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    rotation = q * np.sign(np.diag(r))
    if np.linalg.det(rotation) < 0:
        rotation[:, 0] *= -1.0
    points = np.asarray(local, dtype=np.float64) @ rotation.T + rng.uniform(0.0, 64.0, size=3)
    lattice = NoiseSpec(frequency=1.0, octaves=spec.octaves, seed=seed, contrast=spec.contrast)
    return solid_noise(points, lattice, octaves)


def tile_cells(spec: NoiseSpec, target_period_m: float = 16.0) -> int:
    """Lattice cells per tile period: a whole number close to ``target_period_m * frequency``."""
    return max(1, int(round(target_period_m * spec.frequency)))


def periodic_tile(spec: NoiseSpec, size_px: int, cells: int) -> np.ndarray:
    """A square uint16 tile (size_px, size_px) that repeats seamlessly; it spans ``cells``
    lattice cells, i.e. ``cells / spec.frequency`` metres. Row index = v, column index = u."""
    import vnoise

    octaves = resolved_octaves(spec, size_px * spec.frequency / cells)
    coordinates = (np.arange(size_px) + 0.5) / size_px * cells
    generator = vnoise.Noise(int(spec.seed) & 0xFFFFFFFF)
    noise = generator.noise3(
        coordinates,
        coordinates,
        np.array([0.5]),
        octaves=octaves,
        repeat_x=cells,
        repeat_y=cells,
        grid_mode=True,
    )[:, :, 0].T  # (x, y) -> rows = y
    return _intensity(noise - noise.mean(), float(noise.std()), spec.contrast)


class TextureCache:
    """In-memory plus optional on-disk cache of generated textures, keyed by their recipe.

    ``directory`` None disables the disk cache. Files are ``<sha1>.npy``, written atomically.
    The in-memory part is shared by the process and keeps at most :attr:`memory_bytes`
    (oldest entries dropped first).
    """

    _memory: dict[str, np.ndarray] = {}
    memory_bytes: int = 1 << 30

    def __init__(self, directory: str | Path | None):
        self.directory = Path(directory).expanduser() if directory is not None else None

    @staticmethod
    def default_directory() -> Path:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        return Path(base) / "hector-cosim" / "textures"

    def get(self, recipe: tuple, make: Callable[[], np.ndarray]) -> np.ndarray:
        """The texture for ``recipe`` (any repr-able tuple), generated by ``make`` if absent."""
        key = hashlib.sha1(repr((GENERATOR_VERSION,) + tuple(recipe)).encode()).hexdigest()
        if key in self._memory:
            return self._memory[key]
        array = None
        path = self.directory / f"{key}.npy" if self.directory is not None else None
        if path is not None and path.is_file():
            try:
                array = np.load(path, allow_pickle=False)
            except (OSError, ValueError):
                array = None  # a damaged file: regenerate
        if array is None:
            array = np.ascontiguousarray(make())
            if path is not None:
                self._store(path, array)
        self._memory[key] = array
        while len(self._memory) > 1 and sum(a.nbytes for a in self._memory.values()) > (
            self.memory_bytes
        ):
            del self._memory[next(iter(self._memory))]
        return array

    @staticmethod
    def _store(path: Path, array: np.ndarray) -> None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp", delete=False) as f:
                np.save(f, array, allow_pickle=False)
                temporary = f.name
            os.replace(temporary, path)
        except OSError:
            pass  # a read-only cache is not an error; the texture is still in memory


def texture_size(extent_m: float, texels_per_m: float, max_px: int) -> int:
    """Texels needed to cover ``extent_m`` at ``texels_per_m``, at least 4, at most ``max_px``."""
    return int(min(max_px, max(4, math.ceil(extent_m * texels_per_m))))
