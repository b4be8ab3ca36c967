"""The vision block at any camera rate (components/vision/rate.py): the same drifting pattern
(the same image motion per second) at 10, 20, 30 and 60 Hz. With ``emd_rate: paper`` the
block runs the 20 Hz model on the frames nearest a 50 ms grid: CAN at 30 and 60 Hz within
10 % of 20 Hz (the EMD at the camera's rate is 0.52 and 0.23 of it); 10 Hz is refused, naming
the factor its CAN would have; at 20 Hz it is bit for bit the EMD at every frame."""

import numpy as np
import pytest

from components.sdk import wire
from components.sdk.free_running import FreeRunner
from components.sdk.protocol import set_up
from components.vision.component import Vision
from components.vision.rate import Grid, drifting, mean_can

POSE = np.array([0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 1.0])
IMAGE = Vision.describe().inputs["image"]


def can(hz, emd_rate="paper", **options):
    """The vision block's mean CAN on the drifting pattern at ``hz``."""
    return mean_can(Vision, hz, emd_rate, **options)


@pytest.mark.parametrize("speed", [30.0, 60.0])
def test_can_at_30_and_60_hz_is_the_20_hz_can_within_10_percent(speed):
    base = can(20.0, "paper", speed_px_s=speed)
    assert base > 1.0  # the pattern moves: a CAN well above the static scene's 0
    for hz in (30.0, 60.0):
        ratio = can(hz, "paper", speed_px_s=speed) / base
        assert ratio == pytest.approx(1.0, abs=0.10), (speed, hz, ratio)
        # the EMD at the camera's own rate is far off: what the grid is for
        assert can(hz, "camera", speed_px_s=speed) / base < 0.7, (speed, hz)


def test_a_camera_slower_than_20_hz_is_refused_naming_its_factor():
    factor = can(10.0, "camera") / can(20.0, "camera")
    assert factor == pytest.approx(2.67, abs=0.01)  # measured: 10 Hz is 2.67 x the 20 Hz CAN
    block = Vision()
    set_up(block, {})
    with pytest.raises(ValueError) as refused:
        block.set_period(100_000_000)
    assert str(refused.value).startswith(
        "emd_rate paper: a 10 Hz camera is slower than the EMD model's 20 Hz; at 10 Hz the "
        f"same image motion gives {factor:.2f} x the 20 Hz CAN"
    )
    stepped = Vision()  # in a scenario the period is the first step's dt
    set_up(stepped, {})
    frame = np.zeros((400, 400), np.uint16)
    with pytest.raises(ValueError, match="a 10 Hz camera is slower than"):
        stepped.step(0, 100_000_000, {"image": frame, "body_pose": POSE})
    measured = FreeRunner(Vision, "image", log=lambda line: None)  # the period from the stamps
    with pytest.raises(ValueError, match="a 10 Hz camera is slower than"):
        for stamp, frame in drifting(10.0, 1.5):
            measured.on_sample("image", wire.encode(IMAGE, frame, stamp))
    assert measured.counters.frames == 11  # refused once the first second is measured
    camera = Vision()  # emd_rate camera takes it, at the camera's rate
    set_up(camera, {"emd_rate": "camera"})
    camera.set_period(100_000_000)
    assert camera.gaze.config.translation_frames == 40  # 4 s at 10 Hz


def test_at_20_hz_the_grid_changes_nothing():
    outputs = {}
    for rate in ("paper", "camera"):
        block = Vision()
        set_up(block, {"emd_rate": rate, "translation_frames": 20, "averaging_frames": 10})
        outputs[rate] = [
            block.step(stamp, 50_000_000, {"image": frame, "body_pose": POSE})
            for stamp, frame in drifting(20.0, 2.0)
        ]
    assert len(outputs["paper"]) == 41
    assert any(float(o["can_measured"]) > 1.0 for o in outputs["paper"])
    assert {int(o["phase"]) for o in outputs["paper"]} == {0, 1}  # translation and rotation
    for paper, camera in zip(outputs["paper"], outputs["camera"], strict=True):
        for name in paper:
            assert np.array_equal(paper[name], camera[name]), name


def test_at_60_hz_two_frames_of_three_repeat_the_outputs_and_the_gaze_counts_20_hz():
    block = Vision()
    set_up(block, {})
    block.set_period(16_666_667)
    assert block.gaze.config.translation_frames == 80  # 4 s at the model's 20 Hz
    results = [
        block.step(stamp, 16_666_667, {"image": frame, "body_pose": POSE})
        for stamp, frame in drifting(60.0, 0.5)
    ]
    for k, result in enumerate(results):
        if k % 3:  # between two grid points: the last taken frame's values in new arrays
            taken = results[k - k % 3]
            assert all(np.array_equal(result[n], taken[n]) for n in result), k
            assert result["nearness"] is not taken["nearness"]
    assert not np.array_equal(results[9]["nearness"], results[6]["nearness"])  # the model moves


def test_the_grid_takes_the_frame_nearest_each_50_ms_point():
    grid = Grid(period_ns=33_333_333)  # 30 Hz: frames 0, 33.3, 66.7, 100, 133.3, 166.7, 200 ms
    taken = [grid.take(round(k * 1e9 / 30)) for k in range(7)]
    assert [steps for steps, _ in taken] == [1, 0, 1, 1, 0, 1, 1]
    # each taken difference scaled to 50 ms: 66.7 ms x 0.75, 33.3 ms x 1.5
    assert [round(scale, 6) for steps, scale in taken if steps] == [1.0, 0.75, 1.5, 0.75, 1.5]
    late = Grid()  # 20 Hz with a frame lost: the model steps two points, its scale stays 1
    assert [late.take(t) for t in (0, 50_000_000, 150_000_000)] == [(1, 1.0), (1, 1.0), (2, 1.0)]


def test_the_start_line_says_what_the_block_does_with_the_rate():
    assert Vision.rate_line({"emd_rate": "paper"}).startswith(
        "EMD rate: the paper's 20 Hz (emd_rate paper): the frame nearest each 50 ms point"
    )
    assert "a camera slower than 18.2 Hz is refused" in Vision.rate_line({})
    camera = Vision.rate_line({"emd_rate": "camera"})
    assert camera.startswith("EMD rate: the camera's (emd_rate camera)")
    assert "CAN x 2.7 of the 20 Hz one at 10 Hz, x 0.52 at 30 Hz" in camera
