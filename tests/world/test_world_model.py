"""The world model as plain data: ``World.from_dict`` is the exact inverse of ``World.to_dict``
(the form a host sends to its components), with nothing checked or placed, and the model
imports nothing of the framework."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from components.world import (
    Cylinder,
    Goal,
    Mesh,
    MeshTexture,
    Pose2D,
    Room,
    Texture,
    World,
    goal_direction,
    wrap_angle,
    yaw_from_pose,
)
from components.world.reader import parse_world

ROOT = Path(__file__).resolve().parents[2]
TRUNKS = ROOT / "scenarios" / "forest" / "trunks.obj"


def floats_of(value, path="world"):
    """Every float in a world, by its path, as its exact bits (``float.hex``)."""
    if isinstance(value, float):
        yield path, value.hex()
    elif dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            yield from floats_of(getattr(value, f.name), f"{path}.{f.name}")
    elif isinstance(value, tuple):
        for i, item in enumerate(value):
            yield from floats_of(item, f"{path}[{i}]")


def read(world: dict) -> World:
    parsed, problems = parse_world(world, base_dir=ROOT / "scenarios")
    assert problems == []
    return parsed


WORLDS = {
    "empty": {},
    "room_and_cylinders": {
        "room": {"size": [14, 12.5, 10], "center": [0.25, -1]},
        "cylinders": [{"center": [2, 0], "radius": 1.0, "height": 10}, {"center": [-3, 3.5]}],
        "start": {"position": [-5, 0], "yaw": 3},
        "goal": {"position": [5, 0], "radius": 0.4},
    },
    "random_cylinders": {
        "room": {"size": [25, 25, 10]},
        "cylinders": [{"center": [0, 8], "radius": 0.5, "name": "mine"}],
        "random_cylinders": {"count": 30, "radius": [0.25, 1.0], "seed": 1, "keep_clear": [[3, 3]]},
        "start": {"position": [-10, 0], "yaw": -57},
        "goal": {"position": [10, 0]},
    },
    "meshes_with_their_own_textures": {
        "meshes": [
            {
                "path": str(TRUNKS),
                "position": [1, 2, 0],
                "yaw": 12,
                "scale": 0.5,
                "name": "trunks",
                "texture": {"seed": 11, "vertical_stretch": 4.0, "frequency": 3.3},
            },
            {"path": "forest/trunks.obj", "yaw": 0.1},
        ],
        "texture": {"frequency": 2.0, "octaves": 4, "seed": 7, "contrast": 0.75},
        "ground": {"friction": 0.7, "texture": False},
        "start": {"position": [-24.415, 0.1], "yaw": 0.3},
    },
    "per_object_mapping_and_rendered_obstacles": {
        "room": {"size": [14, 14, 10]},
        "cylinders": [{"center": [0, 0], "radius": 1.0}],
        "texture": {"mapping": "per_object", "cells_per_object": 12.5, "seed": 3},
        "obstacles": "rendered",
        "collision_margin": 0.25,
        "start": {"position": [-5, 0], "yaw": 105},
    },
}


@pytest.mark.parametrize("name", sorted(WORLDS))
def test_from_dict_is_the_exact_inverse_of_to_dict(name):
    world = read(WORLDS[name])
    back = World.from_dict(world.to_dict())
    assert back == world
    assert dict(floats_of(back)) == dict(floats_of(world))  # bit for bit, not only ==
    # the host's path: the dict as JSON on the wire
    assert World.from_dict(json.loads(json.dumps(world.to_dict()))) == world


def test_the_worlds_cover_what_a_world_holds():
    worlds = {name: read(data) for name, data in WORLDS.items()}
    assert worlds["empty"].goal is None and worlds["room_and_cylinders"].goal is not None
    assert len(worlds["random_cylinders"].cylinders) == 31
    meshes = worlds["meshes_with_their_own_textures"].meshes
    assert meshes[0].texture is not None and meshes[1].texture is None
    per_object = worlds["per_object_mapping_and_rendered_obstacles"]
    assert per_object.texture.mapping == "per_object" and per_object.obstacles == "rendered"


def test_a_world_built_in_code_comes_back_equal():
    world = World(
        room=Room((10.0, 8.0, 4.0), (1.0, 2.0)),
        cylinders=(Cylinder((1.0, 1.0), 0.5, 3.0), Cylinder((2.0, -2.0), 0.25, 1.0, "post")),
        meshes=(
            Mesh(str(TRUNKS), (0.0, 1.0, 0.0), math.radians(24), 2.0, "a"),
            Mesh(str(TRUNKS), texture=MeshTexture(1.5, 3, 2**63 - 1, 0.5, 1 / 64)),
        ),
        texture=Texture(3.0, 8, 5, 2.0, "per_object", 7.0),
        ground_friction=0.5,
        ground_textured=False,
        start=Pose2D((0.5, -0.5), math.radians(-3)),
        goal=Goal((3.0, 3.0), 1.0),
        collision_margin=0.0,
        obstacles="rendered",
    )
    assert World.from_dict(world.to_dict()) == world
    assert dict(floats_of(World.from_dict(world.to_dict()))) == dict(floats_of(world))


def test_a_yaw_read_from_degrees_is_written_back_as_those_degrees():
    """math.degrees(math.radians(3)) is 3.0000000000000004, whose radians are one ulp off the
    yaw read: the dict form gives the degrees that come back exactly."""
    world = read(
        {"start": {"position": [0, 0], "yaw": 3}, "meshes": [{"path": str(TRUNKS), "yaw": 57}]}
    )
    data = world.to_dict()
    assert data["start"]["yaw"] == 3.0 and data["meshes"][0]["yaw"] == 57.0
    assert World.from_dict(data).start.yaw == math.radians(3)
    assert parse_world(data)[0] == world  # the dict is a world the reader reads back so


def test_from_dict_checks_and_places_nothing():
    """A dict form holds a valid world with every cylinder listed: it is taken as it is (a
    start outside the room, no mesh file read, no random placement)."""
    data = read(WORLDS["random_cylinders"]).to_dict()
    data["start"]["position"] = [100.0, 100.0]
    data["meshes"] = [
        {
            "path": "/nowhere/missing.obj",
            "position": [0, 0, 0],
            "yaw": 0.0,
            "scale": 1.0,
            "name": "m",
        }
    ]
    world = World.from_dict(data)
    assert world.start.position == (100.0, 100.0)
    assert world.meshes[0].path == "/nowhere/missing.obj"
    assert len(world.cylinders) == 31


def test_the_model_imports_nothing_of_the_framework():
    code = (
        "import sys, components.world, components.world.model\n"
        "framework = sorted(m for m in sys.modules if m.startswith('components.sdk'))\n"
        "reader = 'components.world.reader' in sys.modules\n"
        "print(framework, reader)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[] False"


def pose(x=0.0, y=0.0, yaw=0.0):
    """A body pose [x, y, z, qx, qy, qz, qw] at (x, y) with heading ``yaw`` [rad]."""
    return np.array([x, y, 0.3, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def test_goal_direction_and_yaw():
    assert yaw_from_pose(pose(yaw=1.0)) == pytest.approx(1.0)
    assert goal_direction(pose(yaw=math.pi / 2), (0.0, 10.0)) == pytest.approx(0.0)
    assert goal_direction(pose(), (0.0, 10.0)) == pytest.approx(math.pi / 2)  # left = +
    assert goal_direction(pose(), (0.0, -10.0)) == pytest.approx(-math.pi / 2)
    assert goal_direction(pose(1.0, 1.0, math.radians(170)), (0.0, 0.0)) == pytest.approx(
        math.radians(55.0)
    )  # wraps: bearing -135 deg minus yaw 170 deg = -305 deg = +55 deg
    assert goal_direction(pose(), None) == 0.0
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
