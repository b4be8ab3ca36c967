"""Where obstacles live (``world.obstacles``) and every collision rule of a run.

A robot walks straight at 0.2 m/s for 14 s into a post (r = 0.4 m at x = 1.6 m): with physical
obstacles it is stopped and held in front of it; with rendered-only obstacles its legs and body
pass through, and the body-overlap rule says how deep and for how long. In one process and on
the bus alike (the same trajectory bit for bit). The renderer draws the post either way.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import hector
from components.world import Cylinder, Pose2D, Room, World
from orchestrator.metrics import RunMetrics

POST_X, POST_R = 1.6, 0.4
WALK_THROUGH = f"""
name: walk_through
seed: 0
base_step: 0.01
stop_time: 14
world:
  cylinders:
    - {{center: [{POST_X}, 0], radius: {POST_R}, height: 2.0, name: post}}
  start: {{position: [0, 0], yaw: 0}}
  collision_margin: 0.5
components:
  dynamics: {{component: dynamics}}
  walknet: {{component: walknet}}
  command:
    component: schedule
    parameters: {{times: [0.0], values: [[0.2, 0.0]]}}
connections:
  - {{from: command.value, to: walknet.command}}
  - {{from: walknet.joint_targets, to: dynamics.joint_targets}}
  - {{from: dynamics.joint_angles, to: walknet.joint_angles}}
  - {{from: dynamics.foot_contacts, to: walknet.foot_contacts}}
  - {{from: dynamics.body_velocity, to: walknet.body_velocity}}
robot:
  body_pose: dynamics.body_pose
  camera_pose: dynamics.camera_pose
  contact: dynamics.collision
  overlap: dynamics.obstacle_overlap
  stop_on_collision: false
"""


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("walk_through") / "walk_through.yaml"
    path.write_text(WALK_THROUGH)
    return path


@pytest.fixture(scope="module")
def walks(scenario_file, tmp_path_factory):
    """(reading, execution) -> (summary, x [m] of the body per sample), for both readings, in
    one process and on the bus."""
    out = {}
    for reading in ("rendered", "physical"):
        for execution in ("in_process", "bus"):
            folder = tmp_path_factory.mktemp(f"{reading}_{execution}")
            settings = {"world.obstacles": reading}
            with hector.run(
                scenario_file, set=settings, out=folder, execution=execution, force=True
            ) as result:
                assert result.collision_rules == result.summary["collision_rules"]
                out[reading, execution] = (result.summary, np.array(result.trajectory.x_m))
    return out


def test_rendered_obstacles_let_the_robot_walk_through(walks):
    summary, x = walks["rendered", "in_process"]
    assert summary["outcome"] == "time_limit" and summary["obstacles"] == "rendered"
    assert x[-1] > POST_X + POST_R  # the whole body centre is past the post
    rules = summary["collision_rules"]
    assert rules["contact"] is None and summary["contact"] is None  # nothing to touch
    overlap = rules["body_overlap"]
    assert overlap["hit"] and summary["body_overlap"] is True
    # the legs sweep through the post: links deep inside it for most of the walk
    assert overlap["max_depth_m"] > 0.2 and summary["body_overlap_max_m"] == overlap["max_depth_m"]
    assert 5.0 < overlap["duration_s"] < 14.0 and summary["body_overlap_s"] > 5.0
    # the camera, 0.65 m ahead of the body centre, comes within the margin first, then touches
    margin, touch = rules["camera_margin"], rules["camera_touch"]
    assert margin["hit"] and touch["hit"] and margin["t_s"] < touch["t_s"]
    assert margin["obstacle"] == touch["obstacle"] == "post"
    assert summary["min_camera_clearance_m"] < -0.3  # the camera went near the post's axis


def test_physical_obstacles_stop_the_robot_and_push_it_back(walks):
    summary, x = walks["physical", "in_process"]
    assert summary["outcome"] == "time_limit" and summary["obstacles"] == "physical"
    rules = summary["collision_rules"]
    assert rules["contact"]["hit"] and summary["contact"] is True
    # held in front of the post: the body's front (0.77 m ahead of its centre) at the surface
    assert x.max() < POST_X - POST_R - 0.6
    assert x[-1] < x.max() + 1e-3  # it does not creep through
    # the contact solver keeps the overlap to a touch
    assert rules["body_overlap"]["hit"] and rules["body_overlap"]["max_depth_m"] < 0.01
    assert not rules["camera_touch"]["hit"]
    rendered_x = walks["rendered", "in_process"][1]
    assert rendered_x[-1] - x[-1] > 1.5  # the rendered-only walk went on through


@pytest.mark.parametrize("reading", ["rendered", "physical"])
def test_the_bus_gives_the_same_walk_and_rules(walks, reading):
    in_process, bus = walks[reading, "in_process"], walks[reading, "bus"]
    assert np.array_equal(in_process[1], bus[1])
    assert in_process[0]["collision_rules"] == bus[0]["collision_rules"]


def test_a_named_rule_stops_the_run_at_its_first_hit(walks, scenario_file, tmp_path):
    """Stopping on body_overlap alone ends the rendered walk at the overlap's first time."""
    first = walks["rendered", "in_process"][0]["collision_rules"]["body_overlap"]["t_s"]
    settings = {
        "world.obstacles": "rendered",
        "robot.stop_on_collision": True,
        "robot.collision_rules": ["body_overlap"],
    }
    with hector.run(scenario_file, set=settings, out=tmp_path / "run") as result:
        summary = result.summary
    assert summary["outcome"] == "collision"
    assert summary["reason"] == "collision with an obstacle (a robot link overlaps it)"
    assert summary["collided_with"] == "body_overlap"
    assert summary["simulated_time_s"] == pytest.approx(first, abs=0.011)
    # the camera rules were reported but did not stop it
    assert summary["collision_rules"]["camera_margin"]["hit"]
    assert not summary["collision_rules"]["camera_margin"]["stops_run"]


def test_the_renderer_draws_the_obstacles_either_way():
    from components.renderer.component import Renderer
    from components.sdk.protocol import set_up

    world = World(
        room=Room((8.0, 6.0, 3.0)),
        cylinders=(Cylinder((2.0, 0.0), 0.5, 2.0, "post"),),
        start=Pose2D((0.0, 0.0), 0.0),
    )
    pose = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0])
    fast = {"texels_per_m": 32.0, "texture_cache": "none"}

    def frame(scene: World) -> dict:
        renderer = Renderer()
        try:
            set_up(renderer, fast, 0, 0, scene)
            return renderer.step(0, 50_000_000, {"camera_pose": pose})
        finally:
            renderer.terminate()

    physical = frame(world)
    rendered = frame(dataclasses.replace(world, obstacles="rendered"))
    empty = frame(dataclasses.replace(world, cylinders=()))
    assert np.array_equal(physical["image"], rendered["image"])
    assert np.array_equal(physical["distance"], rendered["distance"])
    # straight ahead (the image centre) the post's surface, 1.5 m away; without it the wall
    centre = tuple(s // 2 for s in physical["distance"].shape[:2])
    assert physical["distance"][centre] == pytest.approx(1.5, abs=0.05)
    assert empty["distance"][centre] == pytest.approx(4.0, abs=0.05)


# --------------------------------------------------------------------------- the rules' figures
def _metrics(path, obstacles: str = "rendered", rules=("contact", "camera_margin")) -> RunMetrics:
    settings = {
        "world.obstacles": obstacles,
        "robot.collision_rules": list(rules),
        "robot.stop_on_collision": True,
    }
    return RunMetrics(hector.load_scenario(path, set=settings))


def _camera(x: float) -> np.ndarray:
    return np.array([x, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0])


def test_camera_rules_measure_to_the_surface(scenario_file):
    metrics = _metrics(scenario_file, rules=("camera_touch",))
    surface = POST_X - POST_R
    for step, x in enumerate([surface - 0.6, surface - 0.4, surface, surface + 0.1]):
        metrics.observe("dynamics", "camera_pose", step * 10_000_000, _camera(x))
    hits = metrics.hits
    assert hits["camera_margin"].t_ns == 10_000_000  # 0.4 m < the 0.5 m margin
    assert hits["camera_touch"].t_ns == 20_000_000  # the distance reaches 0 exactly there
    assert metrics.collided_with == "post"
    assert metrics.verdict({}) == ("collision", "collision with post")


def test_body_overlap_depth_and_duration(scenario_file):
    metrics = _metrics(scenario_file, rules=())
    depths = [0.0, 0.05, 0.12, 0.0, 0.03, 0.0]
    for step, depth in enumerate(depths):
        metrics.observe("dynamics", "obstacle_overlap", step * 10_000_000, np.float64(depth))
    report = metrics.rule_report()
    assert report["body_overlap"]["hit"] and report["body_overlap"]["t_s"] == 0.01
    assert report["body_overlap"]["max_depth_m"] == 0.12
    assert report["body_overlap"]["duration_s"] == pytest.approx(0.03)  # three 10 ms samples
    assert report["contact"] is None  # no physical obstacles: nothing can be touched
    assert metrics.verdict({}) is None  # no rule stops this run


def test_contact_is_reported_only_with_physical_obstacles(scenario_file):
    physical = _metrics(scenario_file, "physical")
    physical.observe("dynamics", "collision", 50_000_000, np.bool_(True))
    report = physical.rule_report()
    assert report["contact"] == {"hit": True, "t_s": 0.05, "obstacle": None, "stops_run": True}
    assert physical.verdict({}) == ("collision", "collision with an obstacle (physical contact)")
    assert _metrics(scenario_file, "rendered").rule_report()["contact"] is None


def test_bad_readings_and_rules_are_one_line_problems(scenario_file):
    problems = hector.validate(
        scenario_file,
        set={"world.obstacles": "ghost", "robot.collision_rules": ["contact", "camera_touches"]},
    )
    lines = [problem.line() for problem in problems]
    assert any("world.obstacles" in line and "physical, rendered" in line for line in lines)
    assert any("robot.collision_rules" in line and "'camera_touches'" in line for line in lines)
    assert len(lines) == 2


def test_a_world_keeps_its_reading_through_its_dict():
    world = World(cylinders=(Cylinder((1.0, 2.0), 0.5, 3.0, "c"),), obstacles="rendered")
    assert world.to_dict()["obstacles"] == "rendered"
    assert "obstacles" not in World().to_dict()  # the default leaves the dict as it was
    assert not world.physical_obstacles and World().physical_obstacles
    assert math.isclose(world.clearance_at(1.0, 3.0)[0], 0.5)
