"""Cost per frame of the vision block, 400 x 400 fisheye frame -> walking command, by stage.

Run: ``.venv/bin/python benchmarks/vision.py`` (no arguments, < 1 min). Frames come from the
analytic ray caster (single-cylinder arena, camera walking at 0.2 m/s, 20 Hz) so the EMDs see
real motion; they are rendered up front and not timed. OpenCV is limited to one thread, so
the figures are for one core. Stages:

* ``remap``: uint16 -> float32 and ``cv2.remap`` onto the 0.5 deg azimuth/elevation grid,
* ``filter``: Gaussian acceptance + sampling to 116 x 116 receptors,
* ``emd``: high-pass, delay, horizontal/vertical EMDs, mu_r,
* ``controller``: eqs. 2-6 and the active-gaze state machine,
* ``component``: ``Vision.step`` end to end (includes building the output dict).

The last line is ``RESULT vision_ms_per_frame=<median of component>``.
"""

from __future__ import annotations

import math
import statistics
import time

import cv2
import numpy as np

from components.lens import EquisolidLens
from components.sdk.protocol import set_up
from components.vision.component import Vision
from components.vision.synthetic import FisheyeRayCaster, Scene, SolidTexture
from components.world import Goal, World, goal_direction, yaw_from_pose

FRAMES = 40
REPEATS = 25
DT_NS = 50_000_000


def main() -> None:
    cv2.setNumThreads(1)
    lens = EquisolidLens()
    caster = FisheyeRayCaster(lens)
    scene = Scene.room(
        cylinders=[(0.0, 0.0, 1.0, 10.0)],
        texture=SolidTexture(2.0, 3, 0, 511.5, 204.6),
        floor_textured=False,
    )
    xs = -4.0 + 0.01 * np.arange(FRAMES)
    images = [caster.render(scene, (x, 0.0, 0.4), 0.0) for x in xs]
    poses = [np.array([x, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0]) for x in xs]

    vision = Vision()
    world = World(goal=Goal((5.0, 0.0)))
    set_up(vision, {}, 0, 0, world)
    stages: dict[str, list[float]] = {
        "remap": [],
        "filter": [],
        "emd": [],
        "controller": [],
        "component": [],
    }
    clock = time.perf_counter
    for repeat in range(REPEATS):
        vision.emd.reset()
        for k in range(FRAMES):
            image, pose = images[k], poses[k]
            t0 = clock()
            remapped = vision.retina.remap(image)
            t1 = clock()
            receptors = vision.retina.filter_and_sample(remapped)
            t2 = clock()
            mu = vision.emd.step(receptors, DT_NS / 1e9)
            t3 = clock()
            heading = vision.controller(mu, goal_direction(pose, vision.goal_xy))
            vision.gaze.step(heading, yaw_from_pose(pose))
            t4 = clock()
            if repeat > 0:  # the first pass warms caches
                stages["remap"].append(t1 - t0)
                stages["filter"].append(t2 - t1)
                stages["emd"].append(t3 - t2)
                stages["controller"].append(t4 - t3)
    vision = Vision()  # a block of its own: the stages above stepped the first one's parts
    set_up(vision, {}, 0, 0, world)
    for repeat in range(REPEATS):
        vision.emd.reset()
        for k in range(FRAMES):
            inputs = {"image": images[k], "body_pose": poses[k]}
            frame = repeat * FRAMES + k  # time goes on: the 20 Hz grid takes every frame
            t0 = clock()
            out = vision.step(frame * DT_NS, DT_NS, inputs)
            if repeat > 0:
                stages["component"].append(clock() - t0)
    # the last frame was computed, not repeated (a repeat keeps the frame counter)
    assert vision._grid.taken == REPEATS * FRAMES - 1, vision._grid.taken
    assert np.isfinite(out["can_measured"])
    print(f"vision block, {lens.width} x {lens.height} fisheye -> 116 x 116 receptors, 1 thread")
    print(f"{'stage':12s} {'median ms':>10s} {'p90 ms':>8s}")
    for name, values in stages.items():
        values_ms = np.asarray(values) * 1e3
        print(f"{name:12s} {np.median(values_ms):10.3f} {np.percentile(values_ms, 90):8.3f}")
    total = statistics.median(stages["component"]) * 1e3
    assert math.isfinite(total)
    print(f"RESULT vision_ms_per_frame={total:.3f}")


if __name__ == "__main__":
    main()
