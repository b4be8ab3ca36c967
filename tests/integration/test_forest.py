"""scenarios/forest.yaml, the stand-in for the paper's natural scene (Fig. 3F): it validates,
|SG| = 48.83 m, the committed trunks are what the seeded generator writes, the trunks are where
the metrics and the dynamics see them (the straight S -> G walk meets some, S and G are clear,
a free path exists), and a short closed-loop run walks without collision."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from components.dynamics.component import Dynamics
from components.sdk.protocol import set_up
from components.world import Pose2D
from orchestrator.runs import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

ROOT = Path(__file__).resolve().parents[2]
FOREST = ROOT / "scenarios" / "forest.yaml"
TRUNKS = ROOT / "scenarios" / "forest" / "trunks.obj"


def _generator():
    spec = importlib.util.spec_from_file_location("make_forest", ROOT / "scenarios/make_forest.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_forest"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


make_forest = _generator()


@pytest.fixture(scope="module")
def world():
    return load_scenario(FOREST).world


@pytest.fixture(scope="module")
def trunks():
    return make_forest.plan_forest()


def test_hector_validate_accepts_the_scenario():
    done = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "validate", str(FOREST)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "ok" in done.stdout


def test_start_goal_distance_is_the_papers(world):
    assert world.room is None and len(world.meshes) == 1
    start, goal = np.array(world.start.position), np.array(world.goal.position)
    assert np.linalg.norm(goal - start) == pytest.approx(48.83, abs=1e-6)
    # the scenario and the generator agree on S and G; the robot faces G
    assert tuple(start) == make_forest.START and tuple(goal) == make_forest.GOAL
    assert world.start.yaw == math.atan2(*(goal - start)[::-1])


def test_committed_trunks_are_what_the_generator_writes(tmp_path):
    assert make_forest.main(["--out", str(tmp_path)]) == 0
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == sorted(p.name for p in TRUNKS.parent.iterdir()) == ["trunks.obj"]
    assert (tmp_path / "trunks.obj").read_bytes() == TRUNKS.read_bytes()
    assert TRUNKS.stat().st_size < 1_000_000  # 0.60 MB


def test_trunks_as_planned(trunks):
    radii = np.array([t.radius for t in trunks])
    heights = np.array([t.height for t in trunks])
    assert len(trunks) == 86
    assert 0.15 <= radii.min() and radii.max() <= 0.6
    assert 9.0 <= heights.min() and heights.max() <= 11.0
    for t in trunks:
        # irregular: the radius varies around and along the trunk
        axis_distance = np.linalg.norm(t.vertices[:, :2] - t.center, axis=1)
        assert np.ptp(axis_distance[axis_distance > 0.05]) > 0.2 * t.radius
    # passable: every gap between footprints >= 2 m, and a free path with 0.6 m clearance
    centres = np.array([t.center for t in trunks])
    footprints = np.array([t.footprint for t in trunks])
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    gaps -= footprints[:, None] + footprints[None]
    assert np.min(gaps[~np.eye(len(trunks), dtype=bool)]) >= make_forest.GAP
    assert make_forest.passable(trunks, clearance=0.6)


def test_trunks_are_where_the_metrics_see_them(world, trunks):
    # at each trunk's base centre the clearance is ~0 (the bottom cap's centre vertex)
    centres = np.array([t.center for t in trunks])
    distance, names = world.clearance(centres)
    assert np.all(distance < 0.005) and set(names) == {"trunks"}
    # 1 m outside a trunk's footprint the nearest surface is >= 1 m away (and this trunk's)
    direction = np.array([math.cos(1.0), math.sin(1.0)])
    outside = centres + np.array([t.footprint + 1.0 for t in trunks])[:, None] * direction
    distance, _ = world.clearance(outside)
    assert np.all(distance >= 1.0 - 1e-9)
    assert np.all(distance <= 1.0 + np.array([t.footprint for t in trunks]))
    # S and G are clear by >= 2 m
    ends = np.array([world.start.position, world.goal.position])
    assert np.all(world.clearance(ends)[0] >= 2.0)
    # the straight S -> G walk brings the camera within the collision margin of >= 3 trunks
    s = np.linspace(0.0, 1.0, 1000)[:, None]  # every 5 cm
    line = ends[0] + s * (ends[1] - ends[0])
    clearance = np.concatenate([world.clearance(chunk)[0] for chunk in np.split(line, 10)])
    blocked = clearance < world.collision_margin
    runs = np.count_nonzero(np.diff(blocked.astype(int)) == 1)
    assert runs >= 3, runs  # 4 trunks
    assert runs == len(make_forest.blocking_trunks(trunks))


def test_the_dynamics_collides_with_a_trunk(world, trunks):
    """Pushed straight at the first trunk on the S -> G line, the body's front (0.77 m ahead
    of its origin) touches the trunk mesh where the trunk's surface is."""
    first = min((trunks[i] for i in make_forest.blocking_trunks(trunks)), key=lambda t: t.center[0])
    x, y = first.center
    start = dataclasses.replace(world, start=Pose2D((x - 2.0, y), 0.0))
    dynamics = Dynamics()
    out = set_up(dynamics, {}, 0, 0, start)
    assert not out["collision"]
    t, dt = dynamics.t_ns, 10_000_000
    for _ in range(300):
        velocities = dynamics.robot.getVelocities()
        velocities[:6] = [0, 0, 0, 0.5, 0, 0]
        dynamics.robot.setVelocities(velocities)
        out = dynamics.step(t, dt, {})
        t += dt
        if out["collision"]:
            break
    dynamics.terminate()
    assert out["collision"] and start.obstacle_names()[int(out["collision_obstacle"])] == "trunks"
    low = first.vertices[(first.vertices[:, 2] < 0.6) & (np.abs(first.vertices[:, 1] - y) < 0.25)]
    assert out["body_pose"][0] + 0.77 == pytest.approx(low[:, 0].min(), abs=0.1)  # 0.03 measured


def test_a_short_closed_loop_run_walks_through_the_forest(tmp_path, world):
    scenario = load_scenario(FOREST, ["stop_time=3", "record.images=false"])
    summary = run_scenario(check(scenario), tmp_path, execution="in_process")
    assert summary["outcome"] == "time_limit"
    assert not summary["collision"]
    forward = summary["final_position_m"][0] - world.start.position[0]
    assert forward > 0.3, forward  # measured 0.51 m in 3 s
    assert summary["min_camera_clearance_m"] > world.collision_margin
    assert summary["nearest_obstacle"] == "trunks"
