"""The true front ends of the vision block (``nearness_source``): the controller steered by the
true nearness 1/d or the ideal translational flow instead of the EMD map, on synthetic distance
images through the lens, and a short closed loop of the shipped scenario that wires them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from components.lens import EquisolidLens
from components.sdk.protocol import resolve_parameters, set_up
from components.vision.component import Vision

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "single_cylinder_true_nearness.yaml"
DT_NS = 50_000_000


def wall_distance(side: str, offset: float) -> np.ndarray:
    """Distance image [m] of a wall parallel to the optical axis, ``offset`` m to the ``side``
    (camera frame y = +-offset); 0 where the wall is not seen."""
    lens = EquisolidLens()
    rows, cols = np.mgrid[0 : lens.height, 0 : lens.width]
    directions, inside = lens.unproject(cols, rows)
    y = directions[..., 1] if side == "left" else -directions[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = offset / y
    return np.where(inside & (y > 1e-6), d, 0.0).astype(np.float32)


def camera_pose(x: float, z: float = 0.4) -> np.ndarray:
    return np.array([x, 0.0, z, 0.0, 0.0, 0.0, 1.0])


def step(vision: Vision, t_ns: int, distance: np.ndarray, x: float) -> dict:
    inputs = {
        "image": np.zeros((400, 400), np.uint16),
        "body_pose": camera_pose(x),
        "distance": distance,
        "camera_pose": camera_pose(x),
    }
    return vision.step(t_ns, DT_NS, inputs)


def test_the_true_sources_add_their_inputs_only_when_chosen():
    def inputs(parameters):
        return set(Vision.describe(parameters).inputs)

    assert inputs({}) == {"image", "body_pose"}
    for source in ("true_nearness", "true_flow"):
        assert inputs({"nearness_source": source}) == {
            "image",
            "body_pose",
            "distance",
            "camera_pose",
        }
    assert Vision.check_parameters({"nearness_source": "lidar"})

    def problems(given):
        return Vision.check_parameters(resolve_parameters(Vision.describe(given), given))

    assert problems({"true_nearness_scale": 0.0}) == [
        "true_nearness_scale must be a finite number > 0, got 0.0"
    ]
    assert problems({"true_flow_scale": -3.0})
    assert problems({"nearness_source": "true_flow"}) == []


def test_true_nearness_is_the_scaled_inverse_distance_and_turns_away():
    vision = Vision()
    set_up(vision, {"nearness_source": "true_nearness", "true_nearness_scale": 10.0}, 0, 0)
    out = step(vision, 0, wall_distance("left", 2.0), 0.0)
    nearness = out["nearness"]
    column = 20  # azimuth +56.25 deg (left), elevation row 58 = -0.75 deg: d = 2 / sin(az) / cos
    az, el = math.radians(86.25 - 1.5 * column), math.radians(-0.75)
    expected = 10.0 * math.sin(az) * math.cos(el) / 2.0
    assert nearness[58, column] == pytest.approx(expected, rel=2e-2)
    assert np.all(nearness[:, 60:] == 0.0)  # nothing on the right
    assert out["can_measured"] > 0.0
    assert out["cad"] < 0.0  # a wall on the left: turn right


def test_true_flow_is_zero_at_rest_and_grows_with_speed():
    vision = Vision()
    set_up(vision, {"nearness_source": "true_flow", "true_flow_scale": 100.0}, 0, 0)
    distance = wall_distance("left", 2.0)
    first = step(vision, 0, distance, 0.0)["nearness"].copy()
    assert np.all(first == 0.0)  # no motion seen yet
    moving = step(vision, DT_NS, distance, 0.01)["nearness"]  # 0.2 m/s forward
    column = 20
    az = math.radians(86.25 - 1.5 * column)
    # |T - (T.r) r| / d = v sin(az) / d, d = 2 / sin(az) at elevation ~0
    expected = 100.0 * 0.2 * math.sin(az) ** 2 / 2.0
    assert moving[58, column] == pytest.approx(expected, rel=3e-2)
    # v sin^2(az) / offset: fastest beside the camera (83 deg), slowest ahead (26 deg)
    assert moving[58, 2] > moving[58, column] > moving[58, 40] > 0.0


@pytest.mark.parametrize("source", ["true_nearness", "true_flow"])
def test_the_shipped_true_source_scenario_steps_in_the_closed_loop(
    tmp_path, read_recording, source
):
    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    scenario = load_scenario(
        SCENARIO, ["stop_time=1.0", f"vision.nearness_source={source}", "record.images=false"]
    )
    summary = run_scenario(check(scenario), tmp_path, execution="in_process")
    assert summary["steps"]["vision"] == 20
    values = read_recording(tmp_path / "recording.mcap")
    can = np.array([v for _, v in values["/vision/can_measured"]])
    assert len(can) == 20 and np.all(np.isfinite(can))
    assert can[-1] > 0.0  # the walls and the cylinder are seen through the true front end
