"""The world model: the one world description shared by dynamics (collision bodies), renderer
(visuals) and the run metrics (clearance, goal, collision), as plain data.

Frame convention: world frame, z up, the ground plane is z = 0, distances in metres, yaw in
radians counter-clockwise about +z from +x. A box room is centred on ``room.center`` (x, y) and
spans ``size`` = (length along x, width along y, height) with its floor on the ground.

The model checks nothing and imports nothing of the framework (``components.sdk``): a scenario's
``world`` mapping is read into a :class:`World`, with every problem reported, by
:mod:`components.world.reader` (which also documents the YAML fields); a world's own dict form
(:meth:`World.to_dict`, what a host sends to its components) reads back with
:meth:`World.from_dict`. Meshes are read from their files (trimesh) when their geometry is
first asked for (:func:`load_mesh_triangles`).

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

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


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
        """A JSON-ready form (the world a host sends to its components): :meth:`from_dict`
        gives back an equal object, and it is a valid ``world`` mapping of a scenario (every
        cylinder listed, yaw in degrees, mesh paths absolute) that the reader reads back so."""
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
            "start": {"position": list(self.start.position), "yaw": _degrees(self.start.yaw)},
            "collision_margin": self.collision_margin,
        }
        if self.room is not None:
            out["room"] = {"size": list(self.room.size), "center": list(self.room.center)}
        if self.goal is not None:
            out["goal"] = {"position": list(self.goal.position), "radius": self.goal.radius}
        if self.obstacles != World.obstacles:  # a world that leaves it out keeps its dict
            out["obstacles"] = self.obstacles
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> World:
        """The world whose :meth:`to_dict` is ``data``: the same values, bit for bit, and
        nothing checked or placed (a dict made by :meth:`to_dict` holds a valid world with
        every cylinder listed). A yaw comes back exactly where :meth:`to_dict` found degrees
        that give it back (every yaw read from degrees, see :func:`_degrees`)."""
        room, goal = data.get("room"), data.get("goal")
        texture, ground, start = data["texture"], data["ground"], data["start"]
        defaults = Texture()
        return cls(
            room=Room(_floats(room["size"]), _floats(room["center"])) if room else None,
            cylinders=tuple(
                Cylinder(_floats(c["center"]), float(c["radius"]), float(c["height"]), c["name"])
                for c in data["cylinders"]
            ),
            meshes=tuple(_mesh_from_dict(m) for m in data["meshes"]),
            texture=Texture(
                frequency=float(texture["frequency"]),
                octaves=int(texture["octaves"]),
                seed=int(texture["seed"]),
                contrast=float(texture["contrast"]),
                mapping=texture.get("mapping", defaults.mapping),
                cells_per_object=float(texture.get("cells_per_object", defaults.cells_per_object)),
            ),
            ground_friction=float(ground["friction"]),
            ground_textured=ground["texture"],
            start=Pose2D(_floats(start["position"]), math.radians(start["yaw"])),
            goal=Goal(_floats(goal["position"]), float(goal["radius"])) if goal else None,
            collision_margin=float(data["collision_margin"]),
            obstacles=data.get("obstacles", World.obstacles),
        )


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


def _degrees(yaw: float) -> float:
    """``yaw`` [rad] in degrees, as the value whose ``math.radians`` is ``yaw`` again where
    there is one: ``math.degrees`` alone is not always undone by ``math.radians`` (for 3 deg,
    for example, it gives 3.0000000000000004, which comes back one ulp off), so its neighbour
    is taken then (3.0). A yaw that no float of degrees gives (one not made from degrees) is
    ``math.degrees(yaw)``."""
    degrees = math.degrees(yaw)
    if math.radians(degrees) == yaw or not math.isfinite(degrees):
        return degrees
    for neighbour in (math.nextafter(degrees, -math.inf), math.nextafter(degrees, math.inf)):
        if math.radians(neighbour) == yaw:
            return neighbour
    return degrees


def _floats(values) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _mesh_from_dict(data: Mapping[str, Any]) -> Mesh:
    """A :class:`Mesh` from its :func:`_mesh_dict`."""
    texture = data.get("texture")
    return Mesh(
        path=data["path"],
        position=_floats(data["position"]),
        yaw=math.radians(data["yaw"]),
        scale=float(data["scale"]),
        name=data["name"],
        texture=None
        if texture is None
        else MeshTexture(
            frequency=float(texture["frequency"]),
            octaves=int(texture["octaves"]),
            seed=int(texture["seed"]),
            contrast=float(texture["contrast"]),
            vertical_stretch=float(texture["vertical_stretch"]),
        ),
    )


def _mesh_dict(mesh: Mesh) -> dict[str, Any]:
    out: dict[str, Any] = {
        "path": mesh.path,
        "position": list(mesh.position),
        "yaw": _degrees(mesh.yaw),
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


def forget_mesh(path: str) -> None:
    """Drop ``path``'s triangles from :func:`load_mesh_triangles`' cache (a file that read
    but is no usable mesh)."""
    _MESH_CACHE.pop(path, None)


def wrap_angle(angle: float) -> float:
    """Wrap an angle [rad] to (-pi, pi]."""
    wrapped = math.remainder(float(angle), 2.0 * math.pi)
    return math.pi if wrapped <= -math.pi else wrapped


def goal_direction(pose: Sequence[float], goal_xy: Sequence[float] | None) -> float:
    """alpha: direction to the goal relative to the body heading [rad], +left, in (-pi, pi].

    0 if there is no goal or the body stands on it.
    """
    if goal_xy is None:
        return 0.0
    dx = float(goal_xy[0]) - float(pose[0])
    dy = float(goal_xy[1]) - float(pose[1])
    if dx == 0.0 and dy == 0.0:
        return 0.0
    return wrap_angle(math.atan2(dy, dx) - yaw_from_pose(pose))
