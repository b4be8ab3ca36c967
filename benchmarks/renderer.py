"""Renderer benchmark: frames per second of the 30-cylinder room at 400 x 400 on this machine.

Scene: ``components.world.reader.parse_world`` with a 25 x 25 x 10 m room and 30 random cylinders
(radius 0.25..1.0 m), the camera 0.4 m above the floor walking a straight line through the room
at 0.2 m/s, 20 Hz (1 cm per frame) while turning slowly. Reports the per-pass times of profiled
frames (the GL work is finished after each pass, which removes overlap between passes) and the
frame rate of unprofiled frames, which is the number that matters. Run with no arguments; the
last line is ``RESULT renderer_fps=<frames per second>``.

Timings on a shared machine are noisy: per-pass medians and bests are printed, and the result
is the median of three rounds of 100 unprofiled frames.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from components.renderer.component import Renderer  # noqa: E402
from components.sdk.protocol import set_up
from components.world.reader import parse_world  # noqa: E402


def main() -> None:
    world, problems = parse_world(
        {
            "room": {"size": [25, 25, 10]},
            "random_cylinders": {"count": 30, "radius": [0.25, 1.0], "seed": 1},
            "start": {"position": [-10, 0], "yaw": 0},
            "goal": {"position": [10, 0]},
        }
    )
    assert not problems, problems
    renderer = Renderer()
    started = time.perf_counter()
    set_up(renderer, {}, seed=0, start_ns=0, world=world)
    setup_s = time.perf_counter() - started
    engine = renderer.engine
    print(f"GL renderer: {engine.renderer_name}; fisheye pass: {engine.fisheye_mode}")
    print(
        f"atlas {engine.atlas_plan.size[0]} x {engine.atlas_plan.size[1]} texels, "
        f"cube face {engine.options.face_px} px, setup {setup_s:.2f} s (textures cached)"
    )

    def pose(i: int) -> np.ndarray:
        yaw = 0.002 * i
        return np.array(
            [-10.0 + 0.01 * i, 0.0, 0.4, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
        )

    for i in range(5):  # warm-up (shader compilation, first-use allocations)
        renderer.step(i, 50_000_000, {"camera_pose": pose(i)})

    frames = 100
    cube, fisheye, readback = [], [], []
    for i in range(frames):
        p = pose(i)
        engine.render(p[:3], p[3:], profile=True)
        cube.append(engine.timings.cube_s)
        fisheye.append(engine.timings.fisheye_s)
        readback.append(engine.timings.readback_s)

    rates = []
    for _ in range(3):
        started = time.perf_counter()
        for i in range(frames):
            renderer.step(i, 50_000_000, {"camera_pose": pose(i)})
        rates.append(frames / (time.perf_counter() - started))
    renderer.terminate()

    def ms(values: list[float]) -> str:
        return f"median {1e3 * np.median(values):6.2f} ms, best {1e3 * min(values):6.2f} ms"

    print(f"cube-map pass: {ms(cube)}")
    print(f"fisheye pass:  {ms(fisheye)}")
    print(f"read-back:     {ms(readback)}")
    print(f"whole frames (step(), unprofiled): {', '.join(f'{r:.1f}' for r in rates)} fps")
    print(f"RESULT renderer_fps={float(np.median(rates)):.1f}")


if __name__ == "__main__":
    main()
