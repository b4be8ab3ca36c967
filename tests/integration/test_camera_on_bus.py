"""scenarios/camera.yaml: the standing robot's camera pose feeds the renderer process; the
recording holds fisheye frames as foxglove.RawImage (what Foxglove shows as images)."""

import math
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from components.lens import EquisolidLens
from orchestrator.recording.mcap_file import read_messages
from orchestrator.runs import run_scenario
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

CAMERA = Path(__file__).resolve().parents[2] / "scenarios" / "camera.yaml"


@pytest.fixture(scope="module")
def camera_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("camera")
    summary = run_scenario(check(load_scenario(CAMERA, ["stop_time=0.5"])), out)
    return out, summary


def test_frames_are_recorded_as_foxglove_raw_images_at_20_hz(camera_run):
    out, summary = camera_run
    assert summary["steps"] == {"dynamics": 50, "renderer": 10}
    frames = [
        (t, RawImage.FromString(data))
        for topic, schema, t, data in read_messages(out / "recording.mcap")
        if topic == "/renderer/image" and schema == "foxglove.RawImage"
    ]
    assert [t for t, _ in frames] == [k * 50_000_000 for k in range(10)]
    image = frames[-1][1]
    assert (image.width, image.height, image.encoding, image.step) == (400, 400, "mono16", 800)
    pixels = np.frombuffer(image.data, "<u2").reshape(400, 400)
    assert pixels.max() <= 1023 and pixels.std() > 50  # 10-bit, textured
    assert pixels[0, 0] == 0 and pixels[399, 399] == 0  # outside the image circle


def test_distance_image_sees_the_cylinder_where_the_lens_law_puts_it(camera_run, read_recording):
    out, _ = camera_run
    values = read_recording(out / "recording.mcap")
    _, distance = values["/renderer/distance"][-1]
    _, camera = values["/dynamics/camera_pose"][-1]
    # the cylinder (r = 1 m at the origin) straight ahead of the camera
    to_surface = math.hypot(camera[0], camera[1]) - 1.0
    assert distance[199:201, 199:201].mean() == pytest.approx(to_surface, abs=0.02)
    # its half-width seen from the camera, through r = 2 f sin(theta / 2)
    half_angle = math.asin(1.0 / math.hypot(camera[0], camera[1]))
    lens = EquisolidLens()
    expected = 2 * 2 * lens.focal_px * math.sin(half_angle / 2)
    row = distance[199]
    near = np.flatnonzero((row > 0) & (row < to_surface + 1.0))
    assert near.max() - near.min() + 1 == pytest.approx(expected, abs=2.0)
