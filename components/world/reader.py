"""The world's reader: a scenario's ``world`` mapping -> a :class:`components.world.World`,
with every problem found reported at once (:class:`components.sdk.problems.Problem`), read
through :class:`components.sdk.fields.FieldReader` as the field tables below say
(``orchestrator.scenario.schema`` writes the same tables into the scenario's JSON Schema).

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
``texture`` (see :class:`components.world.MeshTexture`) replaces the world texture on that mesh; the fields it
leaves out are the world texture's.

``random_cylinders`` are placed here, once (:func:`place_random_cylinders`): the world read
lists them with the other cylinders, and so does its dict form.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from components.sdk.fields import FieldReader
from components.sdk.problems import Field, Problem, one_line
from components.world.model import (
    OBSTACLE_READINGS,
    TEXTURE_MAPPINGS,
    Cylinder,
    Goal,
    Mesh,
    MeshTexture,
    Pose2D,
    Room,
    Texture,
    World,
    forget_mesh,
    load_mesh_triangles,
)

MESH_FIX = "give a triangle mesh file (OBJ, PLY, STL, GLB, ...)"


def mesh_file_problem(path: str) -> str | None:
    """None if ``path`` reads as a triangle mesh with finite vertices (then it is cached for
    :func:`components.world.load_mesh_triangles`), else what is wrong, on one line."""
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
        forget_mesh(path)
        return "not a mesh: no triangles in it"
    if not np.all(np.isfinite(vertices)):
        forget_mesh(path)
        return "not a usable mesh: it has non-finite vertex coordinates"
    return None


# --------------------------------------------------------------------------- field tables
#: The fields of each ``world`` mapping: :func:`parse_world` takes their names, defaults and
#: rules from here, and ``orchestrator.scenario.schema`` writes them into the scenario's
#: JSON Schema.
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
        fix="world: frequency cells per metre everywhere; per_object: cells_per_object cells"
        " across each surface",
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
        "list",
        "vertical cylinders on the ground",
        fields=CYLINDER_FIELDS,
        nullable=True,
        fix="write - {center: [x, y], radius: r}",
    ),
    "random_cylinders": Field(
        "mapping",
        "non-overlapping cylinders at seeded random positions",
        fields=RANDOM_CYLINDERS_FIELDS,
    ),
    "meshes": Field(
        "list",
        "static triangle meshes from files",
        fields=MESH_FIELDS,
        nullable=True,
        fix="write - {path: file.obj}",
    ),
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
        fix="physical: collision bodies in the dynamics; rendered: drawn and measured only",
    ),
}


# --------------------------------------------------------------------------- reading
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
    reader = FieldReader(file, prefix)
    if data is None:
        return None, []
    if not isinstance(data, Mapping):
        name = prefix.rstrip(".") or "world"
        fix = "write world: {room: ..., cylinders: [...], start: ..., goal: ...}"
        return None, [Problem(name, f"must be a mapping, got {type(data).__name__}", fix, file)]
    reader.unknown(data, WORLD_FIELDS, "")
    room = _read_room(reader, data)
    cylinders = _read_cylinders(reader, data)
    start = _read_pose(reader, data.get("start"))
    goal = _read_goal(reader, data["goal"]) if "goal" in data else None
    if "random_cylinders" in data:
        raw = data["random_cylinders"]
        cylinders += _read_random_cylinders(reader, raw, room, start, goal, cylinders)
    meshes, mesh_textures = _read_meshes(reader, data, base_dir, check_files)
    texture = Texture(**_read_texture(reader, data.get("texture"), "texture", Texture()))
    for index, raw, path in mesh_textures:
        fields = _read_texture(reader, raw, path, texture, grain=True)
        meshes[index] = dataclasses.replace(meshes[index], texture=MeshTexture(**fields))
    ground = reader.section(data.get("ground"), "ground") or {}
    reader.unknown(ground, GROUND_FIELDS, "ground.")
    world = World(
        room=room,
        cylinders=tuple(cylinders),
        meshes=tuple(meshes),
        texture=texture,
        ground_friction=reader.read(ground, GROUND_FIELDS, "friction", "ground."),
        ground_textured=reader.read(ground, GROUND_FIELDS, "texture", "ground."),
        start=start,
        goal=goal,
        collision_margin=reader.read(data, WORLD_FIELDS, "collision_margin"),
        obstacles=reader.read(data, WORLD_FIELDS, "obstacles"),
    )
    _check_points(reader, world)
    return world, reader.problems


def _read_room(reader: FieldReader, data: Mapping) -> Room | None:
    if "room" not in data:
        return None
    r = reader.section(data["room"], "room") or {}
    reader.unknown(r, ROOM_FIELDS, "room.")
    size = reader.read(r, ROOM_FIELDS, "size", "room.")
    if any(s <= 0 for s in size):
        reader.problem("room.size", f"all sizes must be > 0, got {list(size)}", "use metres")
    return Room(size=size, center=reader.read(r, ROOM_FIELDS, "center", "room."))


def _read_cylinders(reader: FieldReader, data: Mapping) -> list[Cylinder]:
    cylinders = []
    for i, c in enumerate(reader.read(data, WORLD_FIELDS, "cylinders")):
        path = f"cylinders[{i}]."
        c = reader.section(c, path.rstrip(".")) or {}
        reader.unknown(c, CYLINDER_FIELDS, path)
        cylinders.append(
            Cylinder(
                center=reader.read(c, CYLINDER_FIELDS, "center", path),
                radius=reader.read(c, CYLINDER_FIELDS, "radius", path),
                height=reader.read(c, CYLINDER_FIELDS, "height", path),
                name=str(c.get("name") or f"cylinder_{i}"),
            )
        )
    return cylinders


def _read_pose(reader: FieldReader, raw: Any) -> Pose2D:
    """``start``: yaw in degrees in the file, radians in the world."""
    start = reader.section(raw, "start") or {}
    reader.unknown(start, START_FIELDS, "start.")
    return Pose2D(
        position=reader.read(start, START_FIELDS, "position", "start."),
        yaw=math.radians(reader.read(start, START_FIELDS, "yaw", "start.")),
    )


def _read_goal(reader: FieldReader, raw: Any) -> Goal:
    g = reader.section(raw, "goal") or {}
    reader.unknown(g, GOAL_FIELDS, "goal.")
    return Goal(
        position=reader.read(g, GOAL_FIELDS, "position", "goal."),
        radius=reader.read(g, GOAL_FIELDS, "radius", "goal."),
    )


def _read_random_cylinders(
    reader: FieldReader,
    raw: Any,
    room: Room | None,
    start: Pose2D,
    goal: Goal | None,
    existing: list[Cylinder],
) -> list[Cylinder]:
    """The cylinders ``random_cylinders`` places (none after a problem in the world so far:
    they would be placed among values read in place of wrong ones)."""
    path, fields = "random_cylinders.", RANDOM_CYLINDERS_FIELDS
    rc = reader.section(raw, "random_cylinders") or {}
    reader.unknown(rc, fields, path)
    count = reader.read(rc, fields, "count", path)
    radius_range = reader.read(rc, fields, "radius", path)
    if radius_range[0] <= 0 or radius_range[1] < radius_range[0]:
        reader.problem(f"{path}radius", "must be [min, max] with 0 < min <= max", "e.g. [0.25, 1]")
    height = reader.read(rc, fields, "height", path)
    seed = reader.read(rc, fields, "seed", path)
    clear = reader.read(rc, fields, "clear_radius", path)
    if room is None and "region" not in rc:
        reader.problem(
            f"{path}region",
            "needs a room or a region [xmin, ymin, xmax, ymax]",
            "add world.room or random_cylinders.region",
        )
        return []
    if reader.problems:
        return []
    if "region" in rc:  # no default (the room's); this one is the message's example
        region = reader.vector(rc["region"], f"{path}region", 4, (-5.0, -5.0, 5.0, 5.0))
    else:
        hx, hy = room.half_extents
        cx, cy = room.center
        region = (cx - hx, cy - hy, cx + hx, cy + hy)
    keep_clear = [start.position] + ([goal.position] if goal else [])
    extra = rc.get("keep_clear") or []
    if not isinstance(extra, list):
        reader.problem(f"{path}keep_clear", "must be a list of [x, y] points")
        extra = []
    for i, point in enumerate(extra):
        keep_clear.append(reader.vector(point, f"{path}keep_clear[{i}].p", 2))
    placed = place_random_cylinders(
        count, radius_range, height, seed, region, keep_clear, clear, existing
    )
    if len(placed) < count:
        reader.problem(
            f"{path}count",
            f"only {len(placed)} of {count} cylinders fit without overlap",
            "use fewer or smaller cylinders, or a bigger room",
        )
    return placed


def _read_meshes(
    reader: FieldReader, data: Mapping, base_dir: str | Path, check_files: bool
) -> tuple[list[Mesh], list[tuple[int, Any, str]]]:
    """The meshes, and their own textures to read once the world texture is known (their
    defaults): (index into the meshes, the raw mapping, its path)."""
    meshes: list[Mesh] = []
    textures: list[tuple[int, Any, str]] = []
    for i, m in enumerate(reader.read(data, WORLD_FIELDS, "meshes")):
        path = f"meshes[{i}]."
        m = reader.section(m, path.rstrip(".")) or {}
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
                position=reader.read(m, MESH_FIELDS, "position", path),
                yaw=math.radians(reader.read(m, MESH_FIELDS, "yaw", path)),
                scale=reader.read(m, MESH_FIELDS, "scale", path),
                name=str(m.get("name") or f"mesh_{i}"),
            )
        )
        if "texture" in m:
            textures.append((len(meshes) - 1, m["texture"], f"{path}texture"))
    return meshes, textures


def _read_texture(
    reader: FieldReader, raw: Any, path: str, defaults: Texture, grain: bool = False
) -> dict[str, Any]:
    """The fields of a ``texture`` mapping at ``path`` (``texture`` or ``meshes[i].texture``),
    those left out taken from ``defaults``; ``grain`` (a mesh's texture) also reads
    ``vertical_stretch``, else (the world texture) ``mapping`` and ``cells_per_object``."""
    fields = MESH_TEXTURE_FIELDS if grain else TEXTURE_FIELDS
    t = reader.section(raw, path) or {}
    reader.unknown(t, fields, f"{path}.")
    octaves = reader.read(t, fields, "octaves", f"{path}.", defaults.octaves)
    seed = reader.read(t, fields, "seed", f"{path}.", defaults.seed)
    values = {
        "frequency": reader.read(t, fields, "frequency", f"{path}.", defaults.frequency),
        "octaves": octaves,
        "seed": seed,
        "contrast": reader.read(t, fields, "contrast", f"{path}.", defaults.contrast),
    }
    if not grain:
        values["mapping"] = reader.read(t, fields, "mapping", f"{path}.", defaults.mapping)
        cells = reader.read(t, fields, "cells_per_object", f"{path}.", defaults.cells_per_object)
        values["cells_per_object"] = cells if cells > 0 else defaults.cells_per_object
        return values
    spec = fields["vertical_stretch"]  # bounded on both sides: its own message
    stretch = reader.number(
        t.get("vertical_stretch", spec.default),
        f"{path}.vertical_stretch",
        spec.default,
        positive=True,
    )
    if stretch > 0 and not spec.minimum <= stretch <= spec.maximum:
        reader.problem(
            f"{path}.vertical_stretch",
            f"must be in 1/64..64, got {stretch}",
            "e.g. 4 for a vertical grain",
        )
        stretch = 1.0
    values["vertical_stretch"] = stretch
    return values


def _check_points(reader: FieldReader, world: World) -> None:
    """The start and the goal inside the room and outside every cylinder (not checked against
    the cylinders after a problem: they may stand where values read in place of wrong ones
    put them)."""
    points = [("start.position", world.start.position)]
    if world.goal is not None:
        points.append(("goal.position", world.goal.position))
    fallbacks = bool(reader.problems)
    room = world.room
    for label, (x, y) in points:
        if room is not None:
            hx, hy = room.half_extents
            if abs(x - room.center[0]) >= hx or abs(y - room.center[1]) >= hy:
                reader.problem(label, f"{[x, y]} lies outside the room", "move it inside")
        for cylinder in () if fallbacks else world.cylinders:
            if math.hypot(x - cylinder.center[0], y - cylinder.center[1]) < cylinder.radius:
                reader.problem(
                    label,
                    f"{[x, y]} lies inside the obstacle {cylinder.name!r} (a cylinder at "
                    f"{list(cylinder.center)}, radius {cylinder.radius:g} m)",
                    "move it out of the obstacle",
                )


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
