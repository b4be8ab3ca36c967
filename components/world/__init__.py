"""The one world description shared by dynamics (collision bodies), renderer (visuals) and the run
metrics (clearance, goal, collision).

Frame convention: world frame, z up, the ground plane is z = 0, distances in metres, yaw in
radians counter-clockwise about +z from +x. A box room is centred on ``room.center`` (x, y) and
spans ``size`` = (length along x, width along y, height) with its floor on the ground.

Scenario YAML (every field optional except where noted)::

    world:
      room: {size: [14, 14, 10], center: [0, 0]}
      cylinders:
        - {center: [0, 0], radius: 1.0, height: 10.0}
      random_cylinders: {count: 30, radius: [0.25, 1.0], height: 10, seed: 1, clear_radius: 1.5,
                         keep_clear: [[-10, 7.5]]}   # start, goal and these points stay free
      meshes:
        - {path: forest.obj, position: [0, 0, 0], yaw: 0, scale: 1.0,
           texture: {seed: 11, vertical_stretch: 4}}   # optional: this mesh's own texture
      texture: {frequency: 2.0, octaves: 4, seed: 0, contrast: 1.0,
                mapping: world, cells_per_object: 20}   # or mapping: per_object (Panda3D-like)
      ground: {friction: 1.0, texture: true}
      start: {position: [-5, 0], yaw: 0}          # robot body, yaw in degrees in YAML
      goal: {position: [5, 0], radius: 0.5}
      collision_margin: 0.5   # camera closer than this to an obstacle surface = collision
      obstacles: physical     # or rendered: drawn and measured, but not in the dynamics

``yaw`` values are given in degrees in YAML and stored in radians. Every number must be finite;
seeds are integers 0 .. 2**63 - 1. Mesh paths are resolved relative to the scenario file, and
each mesh file must read as a triangle mesh (checked when the world is parsed). A mesh's
``texture`` (see :class:`MeshTexture`) replaces the world texture on that mesh; the fields it
leaves out are the world texture's.

``texture.mapping`` says how the noise is laid onto surfaces. ``world`` (the default): one solid
noise field with ``frequency`` lattice cells per metre on every surface, whatever its size.
``per_object``: as the paper's Panda3D textures (``scale = 0.05``: a lattice period of 5 % of a
texture mapped 0..1 over each surface), every room wall, the floor, the ceiling and each
cylinder get their own noise with ``cells_per_object`` lattice cells across each side of the
surface (a cylinder: around its circumference and along its height; its top cap continues the
side's cells), whatever the surface's size; ``frequency`` is then unused there. The ground
without a room and meshes keep the world mapping. See ``components/renderer/README.md``.

``obstacles`` says where the obstacles (walls, cylinders, meshes) live. ``physical`` (the
default): they are static collision bodies in the dynamics, so a leg or the body touching one
is a contact and is pushed back. ``rendered``: they exist only in the rendered world and the
run metrics (as the paper's Panda3D scenes beside its ODE robot simulation most likely did);
the dynamics has the ground alone, legs and body pass through, and the dynamics reports how
deep a robot link overlaps an obstacle from the same geometry. See :data:`OBSTACLE_READINGS`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from components.sdk.problems import (
    Field,
    Problem,
    ProblemsError,
    check_seed,
    number_fix,
    one_line,
    yaml_float_text,
)


@dataclass(frozen=True)
class Room:
    """A closed box room: four walls, a floor (the ground) and a ceiling."""

    size: tuple[float, float, float]  # length x, width y, height z [m]
    center: tuple[float, float] = (0.0, 0.0)  # [m]

    @property
    def half_extents(self) -> tuple[float, float]:
        return self.size[0] / 2.0, self.size[1] / 2.0


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder standing on the ground."""

    center: tuple[float, float]  # x, y [m]
    radius: float  # [m]
    height: float  # [m]
    name: str = ""


@dataclass(frozen=True)
class MeshTexture:
    """A mesh's own Perlin texture, used on that mesh instead of ``world.texture`` (e.g. bark on
    tree trunks). ``frequency``, ``octaves``, ``seed`` and ``contrast`` mean what they mean in
    :class:`Texture` (``frequency`` across the grain, i.e. horizontally on vertical faces);
    ``vertical_stretch`` makes the noise's lattice cells that many times longer along world z
    than across (a vertical grain, like bark furrows; 1 = isotropic). The renderer maps it
    triplanarly like every mesh texture (see ``components/renderer/scene.py``).
    """

    frequency: float = 2.0
    octaves: int = 4
    seed: int = 0
    contrast: float = 1.0
    vertical_stretch: float = 1.0


@dataclass(frozen=True)
class Mesh:
    """A static triangle mesh from a file (OBJ/PLY/GLB/STL), placed by position, yaw and scale;
    ``texture`` None = the world texture."""

    path: str  # absolute path after validation
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m]
    yaw: float = 0.0  # [rad]
    scale: float = 1.0
    name: str = ""
    texture: MeshTexture | None = None


@dataclass(frozen=True)
class Texture:
    """Perlin-noise texture applied to walls, obstacles and (optionally) the ground.

    ``frequency`` is the base spatial frequency in cycles per metre on the surface; ``octaves``
    adds finer octaves at doubling frequency and halving amplitude; ``contrast`` scales the
    deviation of the texture from mid-grey (1.0 = full range). The paper's Panda3D ``scale = 0.05``
    has no exact metric equivalent; see docs in the renderer README for the chosen value.

    ``mapping`` (one of :data:`TEXTURE_MAPPINGS`): ``"world"`` = ``frequency`` cells per metre
    on every surface; ``"per_object"`` = ``cells_per_object`` lattice cells across each room
    wall, the floor, the ceiling and around / along each cylinder, whatever their size (the
    paper's ``scale = 0.05`` is 1 / 0.05 = 20 cells), each surface with its own seed derived
    from ``seed``. Meshes and the ground without a room keep the world mapping.
    """

    frequency: float = 2.0
    octaves: int = 4
    seed: int = 0
    contrast: float = 1.0
    mapping: str = "world"
    cells_per_object: float = 20.0


#: how the world texture is laid onto surfaces (see :class:`Texture`)
TEXTURE_MAPPINGS = ("world", "per_object")
#: where the obstacles live (``world.obstacles``): static bodies in the dynamics, or only in
#: the rendered world and the run metrics
OBSTACLE_READINGS = ("physical", "rendered")


@dataclass(frozen=True)
class Pose2D:
    position: tuple[float, float]  # [m]
    yaw: float = 0.0  # [rad]


@dataclass(frozen=True)
class Goal:
    position: tuple[float, float]  # [m]
    radius: float = 0.5  # reached when the body centre is within this distance [m]


@dataclass(frozen=True)
class World:
    room: Room | None = None
    cylinders: tuple[Cylinder, ...] = ()
    meshes: tuple[Mesh, ...] = ()
    texture: Texture = field(default_factory=Texture)
    ground_friction: float = 1.0
    ground_textured: bool = True
    start: Pose2D = field(default_factory=lambda: Pose2D((0.0, 0.0), 0.0))
    goal: Goal | None = None
    collision_margin: float = 0.5
    obstacles: str = "physical"  # one of OBSTACLE_READINGS

    @property
    def physical_obstacles(self) -> bool:
        """True when the obstacles are collision bodies in the dynamics."""
        return self.obstacles == "physical"

    # ----------------------------------------------------------------- geometry helpers
    def obstacle_names(self) -> list[str]:
        names = [c.name for c in self.cylinders] + [m.name for m in self.meshes]
        if self.room is not None:
            names += list(WALL_NAMES)
        return names

    def cylinder_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Cylinder centres (n, 2) and radii (n,) as arrays [m]."""
        if not self.cylinders:
            return np.zeros((0, 2)), np.zeros(0)
        centres = np.array([c.center for c in self.cylinders], dtype=float)
        radii = np.array([c.radius for c in self.cylinders], dtype=float)
        return centres, radii

    @functools.cached_property
    def _obstacle_xy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
        """What :meth:`clearance` measures against, made once: the cylinders' centre x and y
        and radii (n,) [m], and each mesh's vertex x and y (m,) [m] in the world frame."""
        centres, radii = self.cylinder_arrays()
        meshes = []
        for mesh in self.meshes:
            vertices = mesh_vertices_world(mesh)
            meshes.append((vertices[:, 0].copy(), vertices[:, 1].copy()))
        return centres[:, 0].copy(), centres[:, 1].copy(), radii, meshes

    @functools.cached_property
    def _obstacle_floats(self) -> list[tuple[str, float, float, float]]:
        """:meth:`clearance_at`'s cylinders, made once from :attr:`_obstacle_xy`: (name,
        centre x, centre y, radius) [m] as Python floats, in :meth:`clearance`'s order."""
        centre_x, centre_y, radii, _ = self._obstacle_xy
        names = [c.name for c in self.cylinders]
        return list(zip(names, centre_x.tolist(), centre_y.tolist(), radii.tolist(), strict=True))

    def _wall_distances(self, x, y) -> tuple:
        """Distances [m] from x, y (floats or arrays) to the room's walls +x, -x, +y, -y (as
        :data:`WALL_NAMES`), inward positive: the one formula of both clearance paths."""
        hx, hy = self.room.half_extents
        cx, cy = self.room.center
        return (cx + hx - x, x - (cx - hx), cy + hy - y, y - (cy - hy))

    def clearance_at(self, x: float, y: float) -> tuple[float, str]:
        """:meth:`clearance` of one point (``x``, ``y``) [m], as the run metrics ask at every
        camera sample: the same distance and name, bit for bit. Without meshes and for a
        finite point it is worked out in Python floats (the same operations in the same order
        as the arrays' path, so the same roundings; ties go to the first obstacle, as
        ``np.argmin`` has them), at a tenth of the arrays' time for one point."""
        if self.meshes or not (math.isfinite(x) and math.isfinite(y)):
            distance, names = self.clearance(np.array([[x, y]], dtype=float))
            return float(distance[0]), names[0]
        best, name = math.inf, ""
        for cylinder, cx, cy, radius in self._obstacle_floats:
            dx, dy = x - cx, y - cy
            d = math.sqrt(dx * dx + dy * dy) - radius
            if d < best or not name:
                best, name = d, cylinder
        if self.room is not None:
            for wall, d in zip(WALL_NAMES, self._wall_distances(x, y), strict=True):
                if d < best or not name:
                    best, name = d, wall
        return best, name

    def clearance(self, points_xy: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """Horizontal distance [m] from each point (n, 2) to the nearest obstacle surface
        (cylinders and room walls; meshes by their vertices), and that obstacle's name.

        Negative inside a cylinder or outside the room. The run metrics ask at every camera
        sample: distances are ``sqrt(dx * dx + dy * dy)`` of the point minus the centre or
        vertex, the same values as ``np.linalg.norm`` gives (a mesh's least squared distance
        is taken before the root), at a tenth of its time for a mesh of 10^4 vertices.
        """
        points = np.atleast_2d(np.asarray(points_xy, dtype=float))
        px, py = points[:, 0, None], points[:, 1, None]
        centre_x, centre_y, radii, meshes = self._obstacle_xy
        candidates: list[np.ndarray] = []
        labels: list[str] = []
        if len(radii):
            dx, dy = px - centre_x[None], py - centre_y[None]
            candidates.append(np.sqrt(dx * dx + dy * dy) - radii[None])
            labels += [c.name for c in self.cylinders]
        if self.room is not None:
            candidates.append(np.stack(self._wall_distances(points[:, 0], points[:, 1]), axis=1))
            labels += list(WALL_NAMES)
        for mesh, (vertex_x, vertex_y) in zip(self.meshes, meshes, strict=True):
            dx, dy = px - vertex_x[None], py - vertex_y[None]
            candidates.append(np.sqrt(np.min(dx * dx + dy * dy, axis=1))[:, None])
            labels.append(mesh.name)
        if not candidates:
            return np.full(len(points), np.inf), [""] * len(points)
        all_d = np.concatenate(candidates, axis=1)
        index = np.argmin(all_d, axis=1)
        return all_d[np.arange(len(points)), index], [labels[i] for i in index]

    def goal_distance(self, point_xy: np.ndarray) -> float:
        if self.goal is None:
            return math.inf
        return float(np.linalg.norm(np.asarray(point_xy, float) - np.asarray(self.goal.position)))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready form that :func:`parse_world` reads back to an equal object."""
        out: dict[str, Any] = {
            "cylinders": [
                {"center": list(c.center), "radius": c.radius, "height": c.height, "name": c.name}
                for c in self.cylinders
            ],
            "meshes": [_mesh_dict(m) for m in self.meshes],
            "texture": {
                "frequency": self.texture.frequency,
                "octaves": self.texture.octaves,
                "seed": self.texture.seed,
                "contrast": self.texture.contrast,
                **_mapping_dict(self.texture),
            },
            "ground": {"friction": self.ground_friction, "texture": self.ground_textured},
            "start": {"position": list(self.start.position), "yaw": math.degrees(self.start.yaw)},
            "collision_margin": self.collision_margin,
        }
        if self.room is not None:
            out["room"] = {"size": list(self.room.size), "center": list(self.room.center)}
        if self.goal is not None:
            out["goal"] = {"position": list(self.goal.position), "radius": self.goal.radius}
        if self.obstacles != World.obstacles:  # a world that leaves it out keeps its dict
            out["obstacles"] = self.obstacles
        return out


WALL_NAMES = ("wall_+x", "wall_-x", "wall_+y", "wall_-y")


def _mapping_dict(texture: Texture) -> dict[str, Any]:
    """The texture mapping fields that differ from their defaults (a world that leaves them
    out keeps the dict it had before they existed)."""
    defaults = Texture()
    return {
        name: getattr(texture, name)
        for name in ("mapping", "cells_per_object")
        if getattr(texture, name) != getattr(defaults, name)
    }


def _mesh_dict(mesh: Mesh) -> dict[str, Any]:
    out: dict[str, Any] = {
        "path": mesh.path,
        "position": list(mesh.position),
        "yaw": math.degrees(mesh.yaw),
        "scale": mesh.scale,
        "name": mesh.name,
    }
    if mesh.texture is not None:  # left out when absent: worlds without one keep their dict
        out["texture"] = {
            "frequency": mesh.texture.frequency,
            "octaves": mesh.texture.octaves,
            "seed": mesh.texture.seed,
            "contrast": mesh.texture.contrast,
            "vertical_stretch": mesh.texture.vertical_stretch,
        }
    return out


def yaw_from_pose(pose) -> float:
    """Yaw [rad] (about world +z, counter-clockwise from +x) of a pose [x, y, z, qx, qy, qz, qw]
    (the ``pose`` port convention of ``components.sdk.protocol``)."""
    qx, qy, qz, qw = (float(c) for c in pose[3:7])
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quaternion_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion (qx, qy, qz, qw), normalised first."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@functools.lru_cache(maxsize=64)
def mesh_vertices_world(mesh: Mesh) -> np.ndarray:
    """The mesh's vertices (n, 3) in the world frame [m], computed once per mesh placement
    (``clearance`` asks for them at every camera sample). Treat the array as read-only."""
    vertices, _ = load_mesh_triangles(mesh.path)
    c, s = math.cos(mesh.yaw), math.sin(mesh.yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return vertices * mesh.scale @ rotation.T + np.asarray(mesh.position)


_MESH_CACHE: dict[str, tuple[np.ndarray, np.ndarray]] = {}


def load_mesh_triangles(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) float64 and triangle indices (m, 3) int64 of a mesh file, via trimesh."""
    if path not in _MESH_CACHE:
        import trimesh

        loaded = trimesh.load(path, force="mesh")
        _MESH_CACHE[path] = (
            np.asarray(loaded.vertices, dtype=np.float64),
            np.asarray(loaded.faces, dtype=np.int64),
        )
    return _MESH_CACHE[path]


MESH_FIX = "give a triangle mesh file (OBJ, PLY, STL, GLB, ...)"


def mesh_file_problem(path: str) -> str | None:
    """None if ``path`` reads as a triangle mesh with finite vertices (then it is cached for
    :func:`load_mesh_triangles`), else what is wrong, on one line."""
    if Path(path).suffix.lower() in (".obj", ".off"):  # text formats: trimesh needs UTF-8 here
        try:
            Path(path).read_bytes().decode("utf-8")
        except UnicodeDecodeError as error:
            return f"not a mesh: not UTF-8 text (byte offset {error.start}), e.g. a binary file"
        except OSError as error:
            return f"cannot read the file: {error.strerror or error}"
    try:
        vertices, faces = load_mesh_triangles(path)
    except Exception as error:  # trimesh raises whatever its format readers raise
        return f"not a readable mesh: {one_line(error)}"
    if len(faces) == 0 or len(vertices) == 0:
        _MESH_CACHE.pop(path, None)
        return "not a mesh: no triangles in it"
    if not np.all(np.isfinite(vertices)):
        _MESH_CACHE.pop(path, None)
        return "not a usable mesh: it has non-finite vertex coordinates"
    return None


# --------------------------------------------------------------------------- field tables
#: The fields of each ``world`` mapping: :func:`parse_world` takes their names, defaults and
#: bounds from here, and ``orchestrator.schema`` writes them into the scenario's JSON Schema.
ROOM_FIELDS: dict[str, Field] = {
    "size": Field(
        "vector",
        "length along x, width along y, height",
        (14.0, 14.0, 10.0),
        "m",
        length=3,
        exclusive_minimum=0.0,
    ),
    "center": Field("vector", "centre x, y of the floor", (0.0, 0.0), "m", length=2),
}
CYLINDER_FIELDS: dict[str, Field] = {
    "center": Field("vector", "axis position x, y", (0.0, 0.0), "m", length=2),
    "radius": Field("number", "radius", 1.0, "m", exclusive_minimum=0.0),
    "height": Field("number", "height above the ground", 10.0, "m", exclusive_minimum=0.0),
    "name": Field("any", "obstacle name in the metrics (default cylinder_<index>)"),
}
RANDOM_CYLINDERS_FIELDS: dict[str, Field] = {
    "count": Field("integer", "how many cylinders to place", required=True, minimum=0),
    "radius": Field(
        "vector",
        "[min, max] of the uniform radius, 0 < min <= max",
        (0.25, 1.0),
        "m",
        length=2,
        exclusive_minimum=0.0,
    ),
    "height": Field("number", "height of every cylinder", 10.0, "m", exclusive_minimum=0.0),
    "seed": Field("seed", "seed of the layout", 0),
    "clear_radius": Field(
        "number",
        "free distance around the start, the goal and keep_clear",
        1.5,
        "m",
        minimum=0.0,
    ),
    "region": Field(
        "vector",
        "[xmin, ymin, xmax, ymax] to place them in (default: the room; needs one without a room)",
        None,
        "m",
        length=4,
    ),
    "keep_clear": Field(
        "vectors",
        "more [x, y] points kept free like the start and the goal",
        None,
        "m",
        length=2,
        nullable=True,
    ),
}
TEXTURE_FIELDS: dict[str, Field] = {
    "frequency": Field(
        "number",
        "base spatial frequency on the surface",
        Texture.frequency,
        "1/m",
        exclusive_minimum=0.0,
    ),
    "octaves": Field(
        "integer",
        "finer octaves at doubling frequency and halving amplitude",
        Texture.octaves,
        minimum=1,
        maximum=8,
    ),
    "seed": Field("seed", "noise seed", Texture.seed),
    "contrast": Field(
        "number",
        "deviation from mid-grey (1 = full range)",
        Texture.contrast,
        exclusive_minimum=0.0,
    ),
    "mapping": Field(
        "choice",
        "world: frequency cells per metre on every surface; per_object: cells_per_object cells"
        " across each wall, floor, ceiling and around / along each cylinder (Panda3D-like)",
        Texture.mapping,
        choices=TEXTURE_MAPPINGS,
    ),
    "cells_per_object": Field(
        "number",
        "with mapping per_object: noise lattice cells across each side of a surface"
        " (Panda3D scale = 0.05: 20)",
        Texture.cells_per_object,
        "cells",
        exclusive_minimum=0.0,
    ),
}
#: the fields that only the world texture has: meshes are always mapped in world units
_WORLD_ONLY_TEXTURE_FIELDS = ("mapping", "cells_per_object")
#: a mesh's own texture: the world texture's fields (defaults: world.texture's) plus the grain
MESH_TEXTURE_FIELDS: dict[str, Field] = {
    **{
        name: dataclasses.replace(
            f, default=None, description=f"{f.description} (default: world.texture.{name})"
        )
        for name, f in TEXTURE_FIELDS.items()
        if name not in _WORLD_ONLY_TEXTURE_FIELDS
    },
    "vertical_stretch": Field(
        "number",
        "noise cells this many times longer along z than across (vertical grain)",
        MeshTexture.vertical_stretch,
        minimum=1 / 64,
        maximum=64.0,
    ),
}
MESH_FIELDS: dict[str, Field] = {
    "path": Field(
        "string", "mesh file (OBJ, PLY, STL, GLB, ...), relative to the scenario", required=True
    ),
    "position": Field("vector", "placement x, y, z", (0.0, 0.0, 0.0), "m", length=3),
    "yaw": Field("number", "rotation about +z, counter-clockwise", 0.0, "deg"),
    "scale": Field("number", "scale factor", 1.0, exclusive_minimum=0.0),
    "name": Field("any", "obstacle name in the metrics (default mesh_<index>)"),
    "texture": Field(
        "mapping",
        "this mesh's own texture instead of world.texture",
        fields=MESH_TEXTURE_FIELDS,
        nullable=True,
    ),
}
GROUND_FIELDS: dict[str, Field] = {
    "friction": Field("number", "Coulomb friction of the ground", 1.0, exclusive_minimum=0.0),
    "texture": Field("boolean", "draw the world texture on the ground", True),
}
START_FIELDS: dict[str, Field] = {
    "position": Field("vector", "robot body x, y at the start", (0.0, 0.0), "m", length=2),
    "yaw": Field("number", "heading, counter-clockwise from +x", 0.0, "deg"),
}
GOAL_FIELDS: dict[str, Field] = {
    "position": Field("vector", "goal x, y", (0.0, 0.0), "m", length=2),
    "radius": Field(
        "number", "reached when the body centre is this close", 0.5, "m", exclusive_minimum=0.0
    ),
}
WORLD_FIELDS: dict[str, Field] = {
    "room": Field(
        "mapping",
        "a closed box room: four walls, floor and ceiling",
        fields=ROOM_FIELDS,
        nullable=True,
    ),
    "cylinders": Field(
        "list", "vertical cylinders on the ground", fields=CYLINDER_FIELDS, nullable=True
    ),
    "random_cylinders": Field(
        "mapping",
        "non-overlapping cylinders at seeded random positions",
        fields=RANDOM_CYLINDERS_FIELDS,
    ),
    "meshes": Field("list", "static triangle meshes from files", fields=MESH_FIELDS, nullable=True),
    "texture": Field(
        "mapping",
        "Perlin texture of walls, obstacles and the ground",
        fields=TEXTURE_FIELDS,
        nullable=True,
    ),
    "ground": Field("mapping", "the ground plane z = 0", fields=GROUND_FIELDS, nullable=True),
    "start": Field("mapping", "the robot's start pose", fields=START_FIELDS, nullable=True),
    "goal": Field("mapping", "the goal area", fields=GOAL_FIELDS, nullable=True),
    "collision_margin": Field(
        "number",
        "the camera closer than this to an obstacle surface is a collision",
        0.5,
        "m",
        minimum=0.0,
    ),
    "obstacles": Field(
        "choice",
        "where walls, cylinders and meshes live: physical (collision bodies in the dynamics) "
        "or rendered (drawn and measured only; legs and body pass through)",
        "physical",
        choices=OBSTACLE_READINGS,
    ),
}


# --------------------------------------------------------------------------- parsing
class _Reader:
    """Collects problems while reading nested YAML data."""

    def __init__(self, prefix: str, file: str):
        self.prefix = prefix
        self.file = file
        self.problems: list[Problem] = []

    def problem(self, path: str, message: str, fix: str = "") -> None:
        self.problems.append(Problem(f"{self.prefix}{path}", message, fix, self.file))

    def number(
        self, data: Mapping, key: str, path: str, default=None, minimum=None, positive=False
    ):
        value = data.get(key, default)
        if value is None:
            self.problem(f"{path}{key}", "is required", f"give {key} as a number")
            return default
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.problem(
                f"{path}{key}",
                f"must be a number, got {value!r}",
                number_fix(value, "write a plain number"),
            )
            return default
        if not math.isfinite(value):
            self.problem(f"{path}{key}", f"must be a finite number, got {value}", "e.g. 1.0")
            return default
        if positive and value <= 0:
            self.problem(f"{path}{key}", f"must be > 0, got {value}", "use a positive value")
        elif minimum is not None and value < minimum:
            self.problem(f"{path}{key}", f"must be >= {minimum}, got {value}", "raise it")
        return float(value)

    def vector(self, data: Mapping, key: str, path: str, length: int, default=None):
        value = data.get(key, default)
        ok = (
            isinstance(value, list | tuple)
            and len(value) == length
            and all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value
            )
        )
        numbers = (  # the right shape, but with NaN or inf in it
            isinstance(value, list | tuple)
            and len(value) == length
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        )
        if not ok:
            example = f"write e.g. {list(default) if default is not None else [0.0] * length}"
            if isinstance(value, list | tuple):
                example = next(
                    (number_fix(v, example) for v in value if yaml_float_text(v)), example
                )
            self.problem(
                f"{path}{key}",
                f"must be a list of {length} {'finite ' if numbers else ''}numbers, got {value!r}",
                example,
            )
            return tuple(default) if default is not None else (0.0,) * length
        return tuple(float(v) for v in value)

    def mapping(self, data: Any, path: str) -> Mapping:
        if data is None:
            return {}
        if not isinstance(data, Mapping):
            self.problem(path, f"must be a mapping, got {type(data).__name__}", "use key: value")
            return {}
        return data

    def seed(self, data: Mapping, key: str, path: str, default: int) -> int:
        seed, message, fix = check_seed(data.get(key, default))
        if seed is None:
            self.problem(f"{path}{key}", message, fix)
            return default
        return seed

    def unknown(self, data: Mapping, allowed: Mapping[str, Field] | set[str], path: str) -> None:
        for key in data:
            if key not in allowed:
                self.problem(
                    f"{path}{key}", "unknown field", f"use one of {', '.join(sorted(allowed))}"
                )

    def field(self, data: Mapping, fields: Mapping[str, Field], key: str, path: str):
        """``data[key]`` read as ``fields[key]`` says (a number, vector or seed, with its
        default and bounds)."""
        spec = fields[key]
        if spec.kind == "number":
            if spec.exclusive_minimum not in (None, 0.0) or spec.maximum is not None:
                raise ValueError(f"{path}{key}: bounds the reader does not check")  # a bug here
            return self.number(
                data, key, path, spec.default, spec.minimum, spec.exclusive_minimum == 0.0
            )
        if spec.kind == "vector":
            return self.vector(data, key, path, spec.length, spec.default)
        if spec.kind == "seed":
            return self.seed(data, key, path, spec.default)
        raise ValueError(f"{path}{key}: a {spec.kind} field is read by its own code")


def parse_world(
    data: Any,
    base_dir: str | Path = ".",
    file: str = "",
    prefix: str = "world.",
    check_files: bool = True,
) -> tuple[World | None, list[Problem]]:
    """Read a ``world`` mapping into a :class:`World`, collecting every problem (no exceptions).

    ``check_files``: also read every mesh file (a file that is not a readable triangle mesh is a
    problem here, not an error when a component loads it)."""
    reader = _Reader(prefix, file)
    if data is None:
        return None, []
    if not isinstance(data, Mapping):
        name = prefix.rstrip(".") or "world"
        fix = "write world: {room: ..., cylinders: [...], start: ..., goal: ...}"
        return None, [Problem(name, f"must be a mapping, got {type(data).__name__}", fix, file)]
    reader.unknown(data, WORLD_FIELDS, "")
    room = None
    if "room" in data:
        r = reader.mapping(data["room"], "room")
        reader.unknown(r, ROOM_FIELDS, "room.")
        size = reader.field(r, ROOM_FIELDS, "size", "room.")
        if any(s <= 0 for s in size):
            reader.problem("room.size", f"all sizes must be > 0, got {list(size)}", "use metres")
        room = Room(size=size, center=reader.field(r, ROOM_FIELDS, "center", "room."))

    cylinders: list[Cylinder] = []
    raw_cylinders = data.get("cylinders", []) or []
    if not isinstance(raw_cylinders, list):
        reader.problem("cylinders", "must be a list", "write - {center: [x, y], radius: r}")
        raw_cylinders = []
    for i, c in enumerate(raw_cylinders):
        path = f"cylinders[{i}]."
        c = reader.mapping(c, path.rstrip("."))
        reader.unknown(c, CYLINDER_FIELDS, path)
        cylinders.append(
            Cylinder(
                center=reader.field(c, CYLINDER_FIELDS, "center", path),
                radius=reader.field(c, CYLINDER_FIELDS, "radius", path),
                height=reader.field(c, CYLINDER_FIELDS, "height", path),
                name=str(c.get("name") or f"cylinder_{i}"),
            )
        )

    start_data = reader.mapping(data.get("start"), "start")
    reader.unknown(start_data, START_FIELDS, "start.")
    start = Pose2D(
        position=reader.field(start_data, START_FIELDS, "position", "start."),
        yaw=math.radians(reader.field(start_data, START_FIELDS, "yaw", "start.")),
    )
    goal = None
    if "goal" in data:
        g = reader.mapping(data["goal"], "goal")
        reader.unknown(g, GOAL_FIELDS, "goal.")
        goal = Goal(
            position=reader.field(g, GOAL_FIELDS, "position", "goal."),
            radius=reader.field(g, GOAL_FIELDS, "radius", "goal."),
        )

    if "random_cylinders" in data:
        rc = reader.mapping(data["random_cylinders"], "random_cylinders")
        reader.unknown(rc, RANDOM_CYLINDERS_FIELDS, "random_cylinders.")
        count = rc.get("count")
        lowest = RANDOM_CYLINDERS_FIELDS["count"].minimum
        if not isinstance(count, int) or isinstance(count, bool) or count < lowest:
            reader.problem(
                "random_cylinders.count", f"must be an integer >= {lowest}, got {count!r}"
            )
            count = 0
        radius_range = reader.field(rc, RANDOM_CYLINDERS_FIELDS, "radius", "random_cylinders.")
        if radius_range[0] <= 0 or radius_range[1] < radius_range[0]:
            reader.problem(
                "random_cylinders.radius",
                "must be [min, max] with 0 < min <= max",
                "e.g. [0.25, 1]",
            )
        height = reader.field(rc, RANDOM_CYLINDERS_FIELDS, "height", "random_cylinders.")
        seed = reader.field(rc, RANDOM_CYLINDERS_FIELDS, "seed", "random_cylinders.")
        clear = reader.field(rc, RANDOM_CYLINDERS_FIELDS, "clear_radius", "random_cylinders.")
        if room is None and "region" not in rc:
            reader.problem(
                "random_cylinders.region",
                "needs a room or a region [xmin, ymin, xmax, ymax]",
                "add world.room or random_cylinders.region",
            )
        elif not reader.problems:
            if "region" in rc:
                region = (
                    reader.vector(  # no default (the room's); this one is the message's example
                        rc, "region", "random_cylinders.", 4, (-5.0, -5.0, 5.0, 5.0)
                    )
                )
            else:
                hx, hy = room.half_extents
                cx, cy = room.center
                region = (cx - hx, cy - hy, cx + hx, cy + hy)
            keep_clear = [start.position] + ([goal.position] if goal else [])
            extra = rc.get("keep_clear") or []
            if not isinstance(extra, list):
                reader.problem("random_cylinders.keep_clear", "must be a list of [x, y] points")
                extra = []
            for i, point in enumerate(extra):
                keep_clear.append(
                    reader.vector({"p": point}, "p", f"random_cylinders.keep_clear[{i}].", 2)
                )
            placed = place_random_cylinders(
                count, radius_range, height, seed, region, keep_clear, clear, cylinders
            )
            if len(placed) < count:
                reader.problem(
                    "random_cylinders.count",
                    f"only {len(placed)} of {count} cylinders fit without overlap",
                    "use fewer or smaller cylinders, or a bigger room",
                )
            cylinders.extend(placed)

    meshes: list[Mesh] = []
    mesh_textures: list[tuple[int, Any, str]] = []  # (index into meshes, raw, path): read below
    raw_meshes = data.get("meshes", []) or []
    if not isinstance(raw_meshes, list):
        reader.problem("meshes", "must be a list", "write - {path: file.obj}")
        raw_meshes = []
    for i, m in enumerate(raw_meshes):
        path = f"meshes[{i}]."
        m = reader.mapping(m, path.rstrip("."))
        reader.unknown(m, MESH_FIELDS, path)
        file_path = m.get("path")
        if not isinstance(file_path, str):
            reader.problem(f"{path}path", "is required (a mesh file)", "give path: scene.obj")
            continue
        resolved = Path(file_path)
        if not resolved.is_absolute():
            resolved = Path(base_dir) / resolved
        if not resolved.is_file():
            reader.problem(f"{path}path", f"file not found: {resolved}", "check the path")
        elif check_files:
            problem = mesh_file_problem(str(resolved.resolve()))
            if problem is not None:
                reader.problem(f"{path}path", f"{resolved}: {problem}", MESH_FIX)
        meshes.append(
            Mesh(
                path=str(resolved.resolve()),
                position=reader.field(m, MESH_FIELDS, "position", path),
                yaw=math.radians(reader.field(m, MESH_FIELDS, "yaw", path)),
                scale=reader.field(m, MESH_FIELDS, "scale", path),
                name=str(m.get("name") or f"mesh_{i}"),
            )
        )
        if "texture" in m:
            mesh_textures.append((len(meshes) - 1, m["texture"], f"{path}texture"))

    texture = Texture(**_read_texture(reader, data.get("texture"), "texture", Texture()))
    for index, raw, path in mesh_textures:
        fields = _read_texture(reader, raw, path, texture, grain=True)
        meshes[index] = dataclasses.replace(meshes[index], texture=MeshTexture(**fields))
    ground = reader.mapping(data.get("ground"), "ground")
    reader.unknown(ground, GROUND_FIELDS, "ground.")
    friction = reader.field(ground, GROUND_FIELDS, "friction", "ground.")
    ground_textured = ground.get("texture", GROUND_FIELDS["texture"].default)
    if not isinstance(ground_textured, bool):
        reader.problem("ground.texture", f"must be true or false, got {ground_textured!r}")
        ground_textured = True
    margin = reader.field(data, WORLD_FIELDS, "collision_margin", "")
    obstacles = data.get("obstacles", WORLD_FIELDS["obstacles"].default)
    if not isinstance(obstacles, str) or obstacles not in OBSTACLE_READINGS:
        reader.problem(
            "obstacles",
            f"must be one of {', '.join(OBSTACLE_READINGS)}, got {obstacles!r}",
            "physical: collision bodies in the dynamics; rendered: drawn and measured only",
        )
        obstacles = WORLD_FIELDS["obstacles"].default

    world = World(
        room=room,
        cylinders=tuple(cylinders),
        meshes=tuple(meshes),
        texture=texture,
        ground_friction=friction,
        ground_textured=ground_textured,
        start=start,
        goal=goal,
        collision_margin=margin,
        obstacles=obstacles,
    )
    points = [("start.position", start.position)]
    if goal is not None:
        points.append(("goal.position", goal.position))
    fallbacks = bool(reader.problems)  # values in place of bad ones: no checks derived from them
    for label, (x, y) in points:
        if room is not None:
            hx, hy = room.half_extents
            if abs(x - room.center[0]) >= hx or abs(y - room.center[1]) >= hy:
                reader.problem(label, f"{[x, y]} lies outside the room", "move it inside")
        for cylinder in () if fallbacks else cylinders:
            if math.hypot(x - cylinder.center[0], y - cylinder.center[1]) < cylinder.radius:
                reader.problem(
                    label,
                    f"{[x, y]} lies inside the obstacle {cylinder.name!r} (a cylinder at "
                    f"{list(cylinder.center)}, radius {cylinder.radius:g} m)",
                    "move it out of the obstacle",
                )
    return world, reader.problems


def _read_texture(
    reader: _Reader, raw: Any, path: str, defaults: Texture, grain: bool = False
) -> dict[str, Any]:
    """The fields of a ``texture`` mapping at ``path`` (``texture`` or ``meshes[i].texture``),
    those left out taken from ``defaults``; ``grain`` (a mesh's texture) also reads
    ``vertical_stretch``, else (the world texture) ``mapping`` and ``cells_per_object``."""
    t = reader.mapping(raw, path)
    reader.unknown(t, MESH_TEXTURE_FIELDS if grain else TEXTURE_FIELDS, f"{path}.")
    octaves = t.get("octaves", defaults.octaves)
    low, high = TEXTURE_FIELDS["octaves"].minimum, TEXTURE_FIELDS["octaves"].maximum
    if not isinstance(octaves, int) or isinstance(octaves, bool) or not low <= octaves <= high:
        reader.problem(f"{path}.octaves", f"must be an integer in {low}..{high}, got {octaves!r}")
        octaves = defaults.octaves
    seed = reader.seed(t, "seed", f"{path}.", defaults.seed)
    fields = {
        "frequency": reader.number(t, "frequency", f"{path}.", defaults.frequency, positive=True),
        "octaves": octaves,
        "seed": seed,
        "contrast": reader.number(t, "contrast", f"{path}.", defaults.contrast, positive=True),
    }
    if not grain:
        fields.update(_read_mapping(reader, t, path, defaults))
    else:
        spec = MESH_TEXTURE_FIELDS["vertical_stretch"]
        stretch = reader.number(t, "vertical_stretch", f"{path}.", spec.default, positive=True)
        if stretch > 0 and not spec.minimum <= stretch <= spec.maximum:
            reader.problem(
                f"{path}.vertical_stretch",
                f"must be in 1/64..64, got {stretch}",
                "e.g. 4 for a vertical grain",
            )
            stretch = 1.0
        fields["vertical_stretch"] = stretch
    return fields


def _read_mapping(reader: _Reader, t: Mapping, path: str, defaults: Texture) -> dict[str, Any]:
    """``mapping`` and ``cells_per_object`` of the world texture mapping ``t`` at ``path``."""
    mapping = t.get("mapping", defaults.mapping)
    if not isinstance(mapping, str) or mapping not in TEXTURE_MAPPINGS:
        reader.problem(
            f"{path}.mapping",
            f"must be one of {', '.join(TEXTURE_MAPPINGS)}, got {mapping!r}",
            "world: frequency cells per metre everywhere; per_object: cells_per_object cells"
            " across each surface",
        )
        mapping = defaults.mapping
    cells = reader.number(
        t, "cells_per_object", f"{path}.", defaults.cells_per_object, positive=True
    )
    if cells <= 0:
        cells = defaults.cells_per_object
    return {"mapping": mapping, "cells_per_object": cells}


def place_random_cylinders(
    count: int,
    radius_range: tuple[float, float],
    height: float,
    seed: int,
    region: tuple[float, float, float, float],
    keep_clear: list[tuple[float, float]],
    clear_radius: float,
    existing: list[Cylinder],
    wall_gap: float = 0.5,
    max_tries: int = 20000,
) -> list[Cylinder]:
    """Place up to ``count`` non-overlapping cylinders uniformly at random in ``region``
    (xmin, ymin, xmax, ymax), at least ``clear_radius`` from each ``keep_clear`` point and
    ``wall_gap`` from the region's border. Deterministic for a given seed.
    """
    rng = np.random.default_rng(seed)
    placed: list[Cylinder] = []
    others = list(existing)
    xmin, ymin, xmax, ymax = region
    tries = 0
    while len(placed) < count and tries < max_tries:
        tries += 1
        radius = float(rng.uniform(*radius_range))
        x = float(rng.uniform(xmin + radius + wall_gap, xmax - radius - wall_gap))
        y = float(rng.uniform(ymin + radius + wall_gap, ymax - radius - wall_gap))
        if any(math.hypot(x - px, y - py) < radius + clear_radius for px, py in keep_clear):
            continue
        if any(
            math.hypot(x - o.center[0], y - o.center[1]) < radius + o.radius + 0.3 for o in others
        ):
            continue
        cylinder = Cylinder(
            (x, y), radius, float(height), name=f"cylinder_{len(existing) + len(placed)}"
        )
        placed.append(cylinder)
        others.append(cylinder)
    return placed


def world_from_dict(data: Mapping[str, Any]) -> World:
    """Parse a world dict that is known to be valid (e.g. :meth:`World.to_dict` output)."""
    world, problems = parse_world(dict(data), prefix="world.", check_files=False)
    if problems:
        raise ProblemsError(problems)
    assert world is not None
    return world
