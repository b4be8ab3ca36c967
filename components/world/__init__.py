"""The one world description shared by dynamics (collision bodies), renderer (visuals) and the run
metrics (clearance, goal, collision), in two parts:

* :mod:`components.world.model`: the world as plain data (room, cylinders, meshes, textures,
  start, goal; :class:`World` and its geometry: clearance, the mesh vertices, its dict form),
  re-exported here. It imports nothing of the framework (``components.sdk``), so that a block
  that only reads a world pulls in nothing else.
* :mod:`components.world.reader`: a scenario's ``world`` mapping -> a :class:`World`, every
  problem reported (``parse_world``, the field tables ``WORLD_FIELDS`` ..., the mesh file
  checks, the placement of ``random_cylinders``); import it from there.
"""

from __future__ import annotations

from components.world.model import (
    OBSTACLE_READINGS,
    TEXTURE_MAPPINGS,
    WALL_NAMES,
    Cylinder,
    Goal,
    Mesh,
    MeshTexture,
    Pose2D,
    Room,
    Texture,
    World,
    goal_direction,
    load_mesh_triangles,
    mesh_vertices_world,
    quaternion_matrix,
    wrap_angle,
    yaw_from_pose,
)

__all__ = [
    "OBSTACLE_READINGS",
    "TEXTURE_MAPPINGS",
    "WALL_NAMES",
    "Cylinder",
    "Goal",
    "Mesh",
    "MeshTexture",
    "Pose2D",
    "Room",
    "Texture",
    "World",
    "load_mesh_triangles",
    "mesh_vertices_world",
    "quaternion_matrix",
    "goal_direction",
    "wrap_angle",
    "yaw_from_pose",
]
