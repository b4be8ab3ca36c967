"""scenarios/walk.yaml: dynamics and walknet as separate processes over Zenoh with a scripted
command (straight, then turning on the spot); the recording shows the body path and joints."""

import math
from pathlib import Path

import numpy as np
import pytest

from orchestrator.metrics import read_trajectory
from orchestrator.runs import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

WALK = Path(__file__).resolve().parents[2] / "scenarios" / "walk.yaml"
STRAIGHT_S, TURN_S, TURN_RATE = 6.0, 4.0, 0.2


def yaw_of(pose: np.ndarray) -> float:
    qx, qy, qz, qw = pose[3:7]
    return math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))


@pytest.fixture(scope="module")
def walk_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("walk")
    overrides = [
        f"stop_time={STRAIGHT_S + TURN_S}",
        f"command.times=[0.0, {STRAIGHT_S}]",
        f"command.values=[[0.2, 0.0], [0.0, {TURN_RATE}]]",
    ]
    summary = run_scenario(check(load_scenario(WALK, overrides)), out)
    return out, summary


def test_walk_scenario_records_path_and_joint_signals(walk_run, read_recording):
    out, summary = walk_run
    assert summary["outcome"] == "time_limit"
    assert summary["steps"] == {"dynamics": 1000, "walknet": 1000, "command": 1000}
    values = read_recording(out / "recording.mcap")
    poses = values["/dynamics/body_pose"]
    assert len(poses) == 1001  # initial state + one per 10 ms step
    assert len(values["/dynamics/joint_angles"][0][1]) == 18
    targets = np.array([v for _, v in values["/walknet/joint_targets"]])
    assert targets.shape == (1001, 18) and np.ptp(targets, axis=0).max() > 0.1  # legs move
    assert (out / "trajectory.png").stat().st_size > 10_000
    path = read_trajectory(out / "trajectory.csv")  # t, x, y, yaw of every body-pose sample
    assert path.shape == (1001, 4) and path[-1, 0] == pytest.approx(10.0)
    np.testing.assert_allclose(path[-1, 1:3], poses[-1][1][:2], atol=1e-6)
    assert summary["path_length_m"] > 0.8


def test_straight_then_turn_on_the_spot(walk_run, read_recording):
    out, _ = walk_run
    poses = {t: p for t, p in read_recording(out / "recording.mcap")["/dynamics/body_pose"]}
    at = lambda s: poses[round(s * 100) * 10_000_000]  # noqa: E731
    # straight: between 1 s and the end of the straight stretch, speed near 0.2 m/s, heading kept
    distance = np.linalg.norm(at(STRAIGHT_S)[:2] - at(1.0)[:2])
    speed = distance / (STRAIGHT_S - 1.0)
    assert speed == pytest.approx(0.2, rel=0.2)
    dx, dy = at(STRAIGHT_S)[:2] - at(1.0)[:2]
    assert abs(math.atan2(dy, dx) - yaw_of(at(1.0))) < math.radians(5)  # walks where it faces
    assert abs(yaw_of(at(STRAIGHT_S)) - yaw_of(at(1.0))) < math.radians(5)
    # turning: yaw rate near the command (after a 1 s transition), little translation
    start, end = STRAIGHT_S + 1.0, STRAIGHT_S + TURN_S
    turned = math.remainder(yaw_of(at(end)) - yaw_of(at(start)), 2 * math.pi)
    assert turned / (end - start) == pytest.approx(TURN_RATE, rel=0.25)
    # the body origin sits at the hind leg mounts, ~0.3 m behind the turning centre, so turning
    # 0.6 rad moves it along a chord of ~0.18 m; walking would move it 0.6 m in this time
    assert np.linalg.norm(at(end)[:2] - at(start)[:2]) < 0.25
    assert all(p[2] > 0.1 for p in poses.values())  # the body never sinks to the ground
