"""Triangle geometry and textures of a :class:`components.world.World`, ready for the GPU.

Everything is in the world frame (z up, metres). Each :class:`Batch` is one draw call: a
non-indexed triangle list and a stack of equally sized texture layers.

* ``kind == "uv"``: vertices ``(x, y, z, u, v, layer)``; (u, v) are normalised texture
  coordinates into the batch's layer ``layer``. Every surface's (u, v) is a metric
  parameterisation (u, v proportional to metres along the surface), so the noise frequency in
  cycles/m is the same on every surface.
* ``kind == "triplanar"``: vertices ``(x, y, z, nx, ny, nz)`` (flat face normal); the shader
  blends three planar projections of a periodic tile with period ``period_m`` [m].

Surfaces and their texture (see :mod:`components.renderer.textures`):

* room: four walls unrolled into one strip along the perimeter (u = arc length, v = height),
  a floor and a ceiling, all textured with the solid noise at their own world points;
* cylinders: side unrolled (u = angle, v = height) plus a top cap as a polar band above the side
  (v from h to h + r), solid noise at the 3-D surface points, so the side has no seam;
* ground without a room: a square of half-size ``max_distance`` with a periodic tile;
* meshes: triplanar periodic tile, the world texture's, or the mesh's own (``Mesh.texture``, e.g.
  bark: a tile whose lattice cells are ``vertical_stretch`` times longer along the tile's v, which
  every vertical face's projection maps to world z). One batch per distinct texture. The engine
  keeps one tile period per shader program, so every mesh tile shares the world tile's period
  ``P`` (16 m at the default 2 cells/m): a mesh texture's frequencies are rounded to whole
  lattice cells per ``P`` (within 1 / (2 P) cells/m of the asked values).

With ``world.texture.mapping: per_object`` (``cells`` = ``world.texture.cells_per_object``) the
room and the cylinders are textured per object instead, as Panda3D maps a texture 0..1 over each
surface (:func:`~components.renderer.textures.object_noise`, one seed per object):

* each wall is its own layer (u 0..1 along its width, v 0..1 up): ``cells`` lattice cells along
  the width and ``cells`` up the height; floor and ceiling ``cells`` along x and along y;
* each cylinder's side ``cells`` cells around the circumference and ``cells`` along the height
  (anisotropic where 2 pi r != h: ``cells / (2 pi r)`` cells/m around, ``cells / h`` up). The
  noise is sampled on a virtual cylinder of circumference ``cells`` lattice units, so it closes
  on itself for any ``cells`` (no rounding to whole cells). The top cap is that virtual
  cylinder's top disc: isotropic, the side's cell size around the rim (``cells / (2 pi r)``
  cells/m, ``cells / (2 pi)`` cells from rim to centre), joined to the side without a seam;
* texel density: at least ``texels_per_cell(octaves)`` texels per cell (32 for 4 octaves: the
  finest octave gets 4 texels per cycle) and at least ``texels_per_m`` per metre, each layer side
  at most ``max_texture_px`` (cylinders 4096) and the cylinder stack within ``max_layer_bytes``;
  where that cannot hold every octave, the finest are dropped (per cylinder side and cap);
* the ground without a room and meshes keep the world mapping (an unbounded plane has no size
  to spread cells over; the triplanar mapping has one tile period per shader program).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from components.renderer.textures import (
    NoiseSpec,
    TextureCache,
    _intensity,
    object_noise,
    object_seed,
    periodic_tile,
    resolved_octaves,
    solid_noise,
    texels_per_cell,
    texture_size,
    tile_cells,
)
from components.world import Cylinder, Mesh, MeshTexture, Room, World, mesh_vertices_world

#: intensity [0..1] of a surface drawn without texture (ground.texture: false).
PLAIN_GREY = 0.5


@dataclass
class Batch:
    """One draw call: triangles (``vertices`` float32 (n, 6), n a multiple of 3) and its
    texture layers (uint16 (layers, height, width), row = v, column = u)."""

    name: str
    kind: str
    vertices: np.ndarray
    layers: np.ndarray
    repeat_u: bool = False
    repeat_v: bool = False
    period_m: float = 1.0


@dataclass(frozen=True)
class SceneOptions:
    """How finely to build the scene.

    ``texels_per_m`` [1/m] texel density of the textures, ``max_texture_px`` their largest
    side, ``ground_half_size_m`` [m] of the unbounded ground, ``cylinder_tolerance_m`` [m] the
    largest gap between a true cylinder and its polygon, ``max_layer_bytes`` the memory budget of
    the cylinder texture stack (the density is reduced to fit).
    """

    texels_per_m: float = 64.0
    max_texture_px: int = 8192
    ground_half_size_m: float = 1000.0
    cylinder_tolerance_m: float = 0.002
    max_layer_bytes: int = 256 * 1024 * 1024


@dataclass
class Scene:
    """All batches of a world plus a summary of what was built."""

    batches: list[Batch] = field(default_factory=list)
    triangles: int = 0
    texels: int = 0


def build_scene(
    world: World | None, options: SceneOptions, cache: TextureCache, spec: NoiseSpec | None = None
) -> Scene:
    """Geometry and textures of ``world`` (None: a textured ground only)."""
    if world is None:
        world = World()
    spec = spec or NoiseSpec.from_world_texture(world.texture)
    # per_object: lattice cells per object side; None: the world mapping (cells per metre)
    cells = world.texture.cells_per_object if world.texture.mapping == "per_object" else None
    batches: list[Batch] = []
    room_height = world.room.size[2] if world.room is not None else math.inf
    if world.cylinders:
        batches.append(_cylinders(world.cylinders, room_height, spec, options, cache, cells))
    if world.room is not None and cells is not None:
        batches.extend(
            _room_per_object(world.room, spec, cells, world.ground_textured, options, cache)
        )
    elif world.room is not None:
        batches.extend(_room(world.room, spec, world.ground_textured, options, cache))
    else:
        batches.append(_ground(spec, world.ground_textured, options, cache))
    if world.meshes:
        batches.extend(_meshes(world, spec, options, cache))
    scene = Scene(batches=batches)
    scene.triangles = sum(len(b.vertices) // 3 for b in batches)
    scene.texels = sum(int(b.layers.size) for b in batches)
    return scene


# ------------------------------------------------------------------------------ helpers
def _quads(corners: np.ndarray, uv: np.ndarray, layer: float) -> np.ndarray:
    """Quads (q, 4, 3) corners in order (00, 10, 11, 01) and their uv (q, 4, 2) -> triangles."""
    order = [0, 1, 2, 0, 2, 3]
    positions = corners[:, order].reshape(-1, 3)
    coordinates = uv[:, order].reshape(-1, 2)
    layers = np.full((len(positions), 1), layer)
    return np.concatenate([positions, coordinates, layers], axis=1).astype(np.float32)


def _plain_layer() -> np.ndarray:
    return np.full((1, 4, 4), round(PLAIN_GREY * 65535), dtype=np.uint16)


def _surface_layer(
    cache: TextureCache,
    spec: NoiseSpec,
    recipe: tuple,
    size: tuple[int, int],
    density: float,
    points: callable,
) -> np.ndarray:
    """A (height, width) texture of the solid noise at ``points(u_grid, v_grid)`` (world)."""
    width, height = size
    octaves = resolved_octaves(spec, density)

    def make() -> np.ndarray:
        u = (np.arange(width) + 0.5) / width
        v = (np.arange(height) + 0.5) / height
        uu, vv = np.meshgrid(u, v)
        return solid_noise(points(uu, vv), spec, octaves)

    return cache.get(("solid", spec, octaves, size) + recipe, make)


def _lattice_octaves(spec: NoiseSpec, texels_per_cell: float) -> int:
    """How many of ``spec.octaves`` a texture of ``texels_per_cell`` texels per base lattice
    cell holds (:func:`~components.renderer.textures.resolved_octaves` in lattice units)."""
    return resolved_octaves(NoiseSpec(1.0, spec.octaves, spec.seed, spec.contrast), texels_per_cell)


def _object_layer(
    cache: TextureCache,
    spec: NoiseSpec,
    surface: tuple[str, int],
    recipe: tuple,
    size: tuple[int, int],
    local: callable,
    octaves: tuple[int, int],
    split: int,
) -> np.ndarray:
    """A (height, width) texture of object ``surface`` = (kind, index)'s own noise at the
    lattice points ``local(u_grid, v_grid)`` (..., 3) [cells]; rows ``< split`` with
    ``octaves[0]`` octaves, the rest (a cylinder's cap) with ``octaves[1]``."""
    width, height = size
    seed = object_seed(spec.seed, *surface)

    def make() -> np.ndarray:
        u = (np.arange(width) + 0.5) / width
        v = (np.arange(height) + 0.5) / height
        parts = []
        for rows, count in ((v[:split], octaves[0]), (v[split:], octaves[1])):
            if rows.size:
                uu, vv = np.meshgrid(u, rows)
                parts.append(object_noise(local(uu, vv), spec, count, seed))
        return np.concatenate(parts)

    key = ("object", spec, surface, size, tuple(octaves), split) + recipe
    return cache.get(key, make)


def _plane_layers(
    cache: TextureCache,
    spec: NoiseSpec,
    cells: float,
    surfaces: list[tuple[str, int] | None],
    extents_m: tuple[float, float],
    options: SceneOptions,
) -> np.ndarray:
    """Per-object layers (len(surfaces), height, width) of flat surfaces (kind, index) whose
    largest sides are ``extents_m`` (u, v) [m]: ``cells`` lattice cells along u and along v of
    each; a surface None is plain grey (an untextured floor)."""
    max_px = options.max_texture_px
    per_cell = cells * texels_per_cell(spec.octaves)
    width = texture_size(1.0, max(per_cell, options.texels_per_m * extents_m[0]), max_px)
    height = texture_size(1.0, max(per_cell, options.texels_per_m * extents_m[1]), max_px)
    octaves = _lattice_octaves(spec, min(width, height) / cells)

    def plane(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.stack([u * cells, v * cells, np.zeros_like(u)], axis=-1)

    recipe, size = ("plane", cells), (width, height)
    plain = np.full((height, width), round(PLAIN_GREY * 65535), np.uint16)
    return np.stack(
        [
            plain
            if surface is None
            else _object_layer(cache, spec, surface, recipe, size, plane, (octaves,) * 2, height)
            for surface in surfaces
        ]
    )


# ------------------------------------------------------------------------------ room
def _room(
    room: Room, spec: NoiseSpec, ground_textured: bool, options: SceneOptions, cache: TextureCache
) -> list[Batch]:
    lx, ly, lz = room.size
    x0, y0 = room.center[0] - lx / 2, room.center[1] - ly / 2
    perimeter = 2 * (lx + ly)
    max_px = options.max_texture_px

    # walls: one strip along the perimeter, anticlockwise from (x0, y0): -y, +x, +y, -x walls
    density = min(options.texels_per_m, max_px / perimeter, max_px / lz)
    size = (texture_size(perimeter, density, max_px), texture_size(lz, density, max_px))
    corners_xy = _wall_corners(room)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(corners_xy, axis=0), axis=1))])

    def wall_points(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        s = u * perimeter
        x = np.interp(s, arc, corners_xy[:, 0])
        y = np.interp(s, arc, corners_xy[:, 1])
        return np.stack([x, y, v * lz], axis=-1)

    recipe = ("walls", tuple(room.size), tuple(room.center))
    walls_texture = _surface_layer(cache, spec, recipe, size, density, wall_points)
    quads, uvs = [], []
    for i in range(4):
        (ax, ay), (bx, by) = corners_xy[i], corners_xy[i + 1]
        quads.append([[ax, ay, 0], [bx, by, 0], [bx, by, lz], [ax, ay, lz]])
        ua, ub = arc[i] / perimeter, arc[i + 1] / perimeter
        uvs.append([[ua, 0], [ub, 0], [ub, 1], [ua, 1]])
    walls_vertices = _quads(np.array(quads, float), np.array(uvs, float), 0.0)
    walls = Batch("walls", "uv", walls_vertices, walls_texture[None], repeat_u=True)

    # floor (layer 0) and ceiling (layer 1), u along x, v along y
    density = min(options.texels_per_m, max_px / lx, max_px / ly)
    size = (texture_size(lx, density, max_px), texture_size(ly, density, max_px))
    layers = []
    for name, height in (("floor", 0.0), ("ceiling", lz)):
        if name == "floor" and not ground_textured:
            layers.append(np.full((size[1], size[0]), round(PLAIN_GREY * 65535), np.uint16))
            continue

        def plane_points(u: np.ndarray, v: np.ndarray, height: float = height) -> np.ndarray:
            return np.stack([x0 + u * lx, y0 + v * ly, np.full_like(u, height)], axis=-1)

        recipe = (name, tuple(room.size), tuple(room.center))
        layers.append(_surface_layer(cache, spec, recipe, size, density, plane_points))
    return [walls, _floor_ceiling(room, np.stack(layers))]


#: (u, v) of a quad's corners (00, 10, 11, 01) covering its texture once
_SQUARE_UV = np.array([[[0, 0], [1, 0], [1, 1], [0, 1]]], float)


def _floor_ceiling(room: Room, layers: np.ndarray) -> Batch:
    """Floor (layer 0) and ceiling (layer 1) of ``room``, u along x, v along y."""
    lx, ly, lz = room.size
    x0, y0 = room.center[0] - lx / 2, room.center[1] - ly / 2
    x1, y1 = x0 + lx, y0 + ly
    floor = _quads(np.array([[[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]]]), _SQUARE_UV, 0)
    ceiling = _quads(
        np.array([[[x0, y0, lz], [x1, y0, lz], [x1, y1, lz], [x0, y1, lz]]]), _SQUARE_UV, 1
    )
    return Batch("floor_ceiling", "uv", np.concatenate([floor, ceiling]), layers)


def _wall_corners(room: Room) -> np.ndarray:
    """Floor corners (5, 2) [m] of the walls, anticlockwise from (x0, y0) and closed: wall i
    runs from corner i to i + 1 (the -y, +x, +y, -x walls)."""
    lx, ly, _ = room.size
    x0, y0 = room.center[0] - lx / 2, room.center[1] - ly / 2
    x1, y1 = x0 + lx, y0 + ly
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])


def _room_per_object(
    room: Room,
    spec: NoiseSpec,
    cells: float,
    ground_textured: bool,
    options: SceneOptions,
    cache: TextureCache,
) -> list[Batch]:
    """The room with per-object textures: one layer per wall (u 0..1 along it, v 0..1 up),
    floor and ceiling, each with ``cells`` lattice cells along both of its sides."""
    lx, ly, lz = room.size
    corners_xy = _wall_corners(room)
    quads = []
    for i in range(4):
        (ax, ay), (bx, by) = corners_xy[i], corners_xy[i + 1]
        corners = np.array([[[ax, ay, 0], [bx, by, 0], [bx, by, lz], [ax, ay, lz]]], float)
        quads.append(_quads(corners, _SQUARE_UV, float(i)))
    surfaces = [("wall", i) for i in range(4)]
    walls_layers = _plane_layers(cache, spec, cells, surfaces, (max(lx, ly), lz), options)
    walls = Batch("walls", "uv", np.concatenate(quads), walls_layers)
    floor = ("floor", 0) if ground_textured else None
    planes = _plane_layers(cache, spec, cells, [floor, ("ceiling", 0)], (lx, ly), options)
    return [walls, _floor_ceiling(room, planes)]


# ------------------------------------------------------------------------------ cylinders
def _cylinders(
    cylinders: tuple[Cylinder, ...],
    room_height: float,
    spec: NoiseSpec,
    options: SceneOptions,
    cache: TextureCache,
    cells: float | None = None,
) -> Batch:
    """All cylinders in one batch: a bounding box per cylinder that the shader ray-casts against
    the exact cylinder; one texture layer per cylinder (side, then the cap as a band above it).
    ``cells`` None: the world mapping; a number: per-object textures with that many lattice
    cells around and along each side (:func:`_cylinder_object_layers`)."""
    heights = [min(c.height, room_height) for c in cylinders]
    # a cap at (or above) the ceiling is hidden and would z-fight with it: leave it out
    extents = [
        h + (c.radius if c.height < room_height else 0.0)
        for c, h in zip(cylinders, heights, strict=True)
    ]
    if cells is None:
        layers = _cylinder_world_layers(cylinders, heights, extents, spec, options, cache)
    else:
        layers = _cylinder_object_layers(cylinders, heights, extents, spec, cells, options, cache)
    parts = [
        _cylinder_box(c.center[0], c.center[1], c.radius, h, float(index), extent)
        for index, (c, h, extent) in enumerate(zip(cylinders, heights, extents, strict=True))
    ]
    return Batch("cylinders", "cylinder", np.concatenate(parts), np.stack(layers), repeat_u=True)


def _cylinder_world_layers(
    cylinders: tuple[Cylinder, ...],
    heights: list[float],
    extents: list[float],
    spec: NoiseSpec,
    options: SceneOptions,
    cache: TextureCache,
) -> list[np.ndarray]:
    """World-mapped cylinder layers: the solid noise at each texel's surface point [m]."""
    max_px = min(options.max_texture_px, 4096)
    max_u = max(2 * math.pi * c.radius for c in cylinders)
    max_v = max(extents)
    density = min(options.texels_per_m, max_px / max_u, max_px / max_v)
    budget = options.max_layer_bytes / (2 * len(cylinders))
    density = min(density, math.sqrt(budget / (max_u * max_v)))
    size = (texture_size(max_u, density, max_px), texture_size(max_v, density, max_px))

    layers = []
    for c, h, extent in zip(cylinders, heights, extents, strict=True):
        cx, cy, r = c.center[0], c.center[1], c.radius

        def points(u, v, cx=cx, cy=cy, r=r, h=h, extent=extent):
            angle = u * 2 * math.pi
            s = v * extent
            rho = np.where(s <= h, r, r - (s - h))
            z = np.minimum(s, h)
            return np.stack([cx + rho * np.cos(angle), cy + rho * np.sin(angle), z], axis=-1)

        recipe = ("cylinder", (cx, cy, r, h, extent))
        # every cylinder's texel density is >= density in both directions
        layers.append(_surface_layer(cache, spec, recipe, size, density, points))
    return layers


def _cylinder_object_layers(
    cylinders: tuple[Cylinder, ...],
    heights: list[float],
    extents: list[float],
    spec: NoiseSpec,
    cells: float,
    options: SceneOptions,
    cache: TextureCache,
) -> list[np.ndarray]:
    """Per-object cylinder layers (u = angle / 2 pi, v = metres up the side then in from the
    rim over the cap, over ``extent``, as for the world mapping): ``cells`` lattice cells around
    and along each side, laid out on a virtual cylinder of circumference ``cells`` (seamless
    around for any ``cells``); the cap is its top disc (isotropic, ``cells / (2 pi)`` cells from
    rim to centre). One size for all layers: ``texels_per_cell(octaves)`` per cell around and up
    the side of every cylinder, at least ``texels_per_m`` per metre, within the size limit and
    the memory budget; octaves that the side's or the cap's texels cannot hold are dropped."""
    max_px = min(options.max_texture_px, 4096)
    per_cell = cells * texels_per_cell(spec.octaves)
    circumference = max(2 * math.pi * c.radius for c in cylinders)
    stretch = max(e / h for e, h in zip(extents, heights, strict=True))  # rows per side row
    width = max(per_cell, options.texels_per_m * circumference)
    height = max(per_cell * stretch, options.texels_per_m * max(extents))
    budget = options.max_layer_bytes / (2 * len(cylinders))  # texels per layer
    shrink = min(1.0, math.sqrt(budget / (width * height)))
    size = (texture_size(1.0, width * shrink, max_px), texture_size(1.0, height * shrink, max_px))
    v = (np.arange(size[1]) + 0.5) / size[1]
    radius_cells = cells / (2 * math.pi)  # of the virtual cylinder
    around = size[0] / cells  # texels per cell around, every cylinder
    layers = []
    for index, (c, h, extent) in enumerate(zip(cylinders, heights, extents, strict=True)):
        r = c.radius
        split = int(np.count_nonzero(v * extent <= h))  # side rows, then the cap's
        side = _lattice_octaves(spec, min(around, split / cells))
        cap = _lattice_octaves(spec, min(around, (size[1] - split) / radius_cells))

        def local(u, v, r=r, h=h, extent=extent):
            angle = u * 2 * math.pi
            s = v * extent
            on_side = s <= h
            rho = np.where(on_side, radius_cells, radius_cells * (r - (s - h)) / r)
            z = np.where(on_side, s / h, 1.0) * cells
            return np.stack([rho * np.cos(angle), rho * np.sin(angle), z], axis=-1)

        recipe = ("cylinder", cells, r, h, extent)
        layers.append(
            _object_layer(cache, spec, ("cylinder", index), recipe, size, local, (side, cap), split)
        )
    return layers


#: sides of the prism that bounds each cylinder for the ray-cast (8: 8 % wider than the circle)
PRISM_SIDES = 8


def _cylinder_box(
    cx: float, cy: float, r: float, h: float, layer: float, extent: float
) -> np.ndarray:
    """Vertices (x, y, z, cx, cy, r, h, layer, extent) of a regular prism around the cylinder
    (counter-clockwise seen from outside), grown by 1 mm so that the exact surface lies
    strictly inside; the shader ray-casts the cylinder on the prism's back faces."""
    n = PRISM_SIDES
    outer = (r + 1e-3) / math.cos(math.pi / n)
    angles = 2 * math.pi * (np.arange(n) + 0.5) / n
    ring = np.stack([cx + outer * np.cos(angles), cy + outer * np.sin(angles)], axis=1)
    top = h + 1e-3
    triangles = []
    for i in range(n):
        j = (i + 1) % n
        a0, b0 = (*ring[i], 0.0), (*ring[j], 0.0)
        a1, b1 = (*ring[i], top), (*ring[j], top)
        triangles += [(a0, b0, b1), (a0, b1, a1)]
    for i in range(1, n - 1):
        triangles.append(((*ring[0], top), (*ring[i], top), (*ring[i + 1], top)))
        triangles.append(((*ring[0], 0.0), (*ring[i + 1], 0.0), (*ring[i], 0.0)))
    positions = np.array(triangles, dtype=float).reshape(-1, 3)
    attributes = np.tile([cx, cy, r, h, layer, extent], (len(positions), 1))
    return np.concatenate([positions, attributes], axis=1).astype(np.float32)


# ------------------------------------------------------------------------------ ground, meshes
def _tile_layout(spec: NoiseSpec, options: SceneOptions) -> tuple[int, float, int]:
    """Lattice cells, period [m] and size [texels] of the world texture's periodic tile."""
    cells = tile_cells(spec)
    period = cells / spec.frequency
    size = texture_size(period, options.texels_per_m, min(options.max_texture_px, 2048))
    return cells, period, size


def _tile(spec: NoiseSpec, options: SceneOptions, cache: TextureCache) -> tuple[np.ndarray, float]:
    """The periodic tile (1, size, size) and its period [m]."""
    cells, period, size = _tile_layout(spec, options)
    tile = cache.get(("tile", spec, size, cells), lambda: periodic_tile(spec, size, cells))
    return tile[None], period


def _ground(spec: NoiseSpec, textured: bool, options: SceneOptions, cache: TextureCache) -> Batch:
    half = options.ground_half_size_m
    if textured:
        layers, period = _tile(spec, options, cache)
    else:
        layers, period = _plain_layer(), 1.0
    corners = np.array([[[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]]])
    uv = corners[:, :, :2] / period
    return Batch("ground", "uv", _quads(corners, uv, 0.0), layers, True, True, period)


def grained_tile(
    texture: MeshTexture, period: float, size: int, cache: TextureCache
) -> tuple[np.ndarray, tuple[int, int]]:
    """A square uint16 tile (size, size) spanning ``period`` [m] both ways that repeats
    seamlessly, with ``texture.frequency * period`` lattice cells along u (columns) and
    ``vertical_stretch`` times fewer along v (rows), each rounded to a whole number (>= 1); and
    those two cell counts. Same noise (vnoise, fBm, intensity mapping) as
    :func:`~components.renderer.textures.periodic_tile`, which it equals for a stretch of 1."""
    spec = NoiseSpec.from_world_texture(texture)
    cells_u = max(1, round(period * texture.frequency))
    cells_v = max(1, round(period * texture.frequency / texture.vertical_stretch))

    def make() -> np.ndarray:
        import vnoise

        # octaves must fit the texel density in the finer of the two directions
        finest = NoiseSpec(max(cells_u, cells_v) / period, spec.octaves, spec.seed)
        octaves = resolved_octaves(finest, size / period)
        u = (np.arange(size) + 0.5) / size * cells_u
        v = (np.arange(size) + 0.5) / size * cells_v
        generator = vnoise.Noise(int(spec.seed) & 0xFFFFFFFF)
        noise = generator.noise3(
            u, v, np.array([0.5]), octaves=octaves, repeat_x=cells_u, repeat_y=cells_v
        )
        noise = noise[:, :, 0].T  # (u, v) -> rows = v
        return _intensity(noise - noise.mean(), float(noise.std()), spec.contrast)

    recipe = ("grained_tile", spec, size, cells_u, cells_v)
    return cache.get(recipe, make), (cells_u, cells_v)


def _meshes(
    world: World, spec: NoiseSpec, options: SceneOptions, cache: TextureCache
) -> list[Batch]:
    """One triplanar batch per distinct mesh texture (world texture first), all with the world
    tile's period (the engine sets one period per shader program)."""
    groups: dict[MeshTexture | None, list[Mesh]] = {}
    for mesh in sorted(world.meshes, key=lambda m: m.texture is not None):
        groups.setdefault(mesh.texture, []).append(mesh)
    _, period, size = _tile_layout(spec, options)
    batches = []
    for index, (texture, meshes) in enumerate(groups.items()):
        if texture is None:
            name, layers = "meshes", _tile(spec, options, cache)[0]
        else:
            name, layers = f"meshes_{index}", grained_tile(texture, period, size, cache)[0][None]
        vertices = _mesh_triangles(meshes)
        batches.append(Batch(name, "triplanar", vertices, layers, True, True, period))
    return batches


def _mesh_triangles(meshes: list[Mesh]) -> np.ndarray:
    """Vertices (x, y, z, nx, ny, nz) float32 of the meshes' triangles, flat face normals."""
    from components.world import load_mesh_triangles

    parts = []
    for mesh in meshes:
        vertices = mesh_vertices_world(mesh)
        _, faces = load_mesh_triangles(mesh.path)
        triangles = vertices[faces]  # (m, 3, 3)
        normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.where(length > 0, normals / np.where(length > 0, length, 1), [0, 0, 1])
        normals = np.repeat(normals[:, None], 3, axis=1)
        parts.append(np.concatenate([triangles, normals], axis=2).reshape(-1, 6))
    return np.concatenate(parts).astype(np.float32)
