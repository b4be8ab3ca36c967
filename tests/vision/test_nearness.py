"""Nearness from translational optic flow, through the whole pipeline on ray-cast fisheye frames.

Frames: the analytic ray caster (:mod:`components.vision.synthetic`), solid texture 2 cycles/m
(2 octaves), 10-bit intensities with the renderer's statistics (mean 511.5, std 204.6), camera
translating at 0.2 m/s, 20 Hz.
"""

from __future__ import annotations

import numpy as np
import pytest

from components.sdk.protocol import set_up
from components.vision.synthetic import Scene, SolidTexture

SPEED, DT = 0.2, 0.05
TEXTURE = SolidTexture(frequency=2.0, octaves=2, seed=3, mean=511.5, std=204.6)


def straight(x_end, frames=18, y=0.0):
    """x positions of a walk along +x at 0.2 m/s ending at x_end, and constant y."""
    xs = x_end - SPEED * DT * np.arange(frames)[::-1]
    return xs, np.full(frames, y)


@pytest.mark.parametrize("left, right", [(1.0, 3.0), (3.0, 1.0)])
def test_nearer_wall_gives_larger_nearness(run_pipeline, left, right):
    scene = Scene(texture=TEXTURE, planes=[("y", left), ("y", -right)])
    mu, comanv, headings = run_pipeline(scene, *straight(0.0), z=0.0)
    left_mean, right_mean = mu[:, :58].mean(), mu[:, 58:].mean()  # column < 58: azimuth > 0
    near, far = (left_mean, right_mean) if left < right else (right_mean, left_mean)
    assert near > 1.5 * far
    cad = np.mean([h.cad for h in headings])
    # CAD points away from the nearer wall: wall on the left (COMANV_y > 0) -> CAD < 0
    assert np.sign(comanv[1]) == (1 if left < right else -1)
    assert np.sign(cad) == (-1 if left < right else 1)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_cad_points_away_from_an_obstacle(run_pipeline, side):
    """A cylinder ahead-left (side = +1) or ahead-right (side = -1) in a room."""
    scene = Scene.room(
        cylinders=[(0.0, 0.9 * side, 0.5, 10.0)], texture=TEXTURE, floor_textured=False
    )
    _, comanv, headings = run_pipeline(scene, *straight(-2.0))
    cad = float(np.mean([h.cad for h in headings]))
    assert np.sign(comanv[1]) == side
    assert np.sign(cad) == -side and abs(cad) > np.radians(10)


@pytest.mark.parametrize("comanv_azimuth", ["camera", "stretched"])
def test_can_grows_as_the_obstacle_comes_closer(run_pipeline, comanv_azimuth):
    scene = Scene.room(cylinders=[(0.0, 0.0, 1.0, 10.0)], texture=TEXTURE, floor_textured=False)
    can = []
    for distance in (5.0, 3.0, 2.0, 1.5):
        _, comanv, _ = run_pipeline(scene, *straight(-distance), comanv_azimuth=comanv_azimuth)
        can.append(float(np.hypot(*comanv)))
    if comanv_azimuth == "camera":
        assert np.all(np.diff(can) > 0), can
    else:  # the walls behind the stretched view cancel part of the cylinder far away
        assert can[2] > 2 * max(can[:2]) and can[3] > can[2], can
    # the absolute scale (README): with the 'mean' reading of eq. 2 the paper's n0 = 12 lies
    # between 5 m and 2 m from the cylinder's centre; the 'sum' reading (x 116) would exceed
    # n0 = 12 everywhere in the arena, i.e. W ~ 1 long before avoidance is needed
    assert can[0] < 12.0 < can[2]
    assert 116 * can[0] > 10 * 12.0


def test_component_turns_away_from_an_obstacle_in_the_way(caster):
    """Closed loop through Vision.step: cylinder slightly left of the straight path to the goal;
    after the 80-frame translation the averaged heading and the rotation are to the right."""
    from components.vision.component import Vision
    from components.world import Goal, World

    scene = Scene.room(cylinders=[(0.0, 0.5, 1.0, 10.0)], texture=TEXTURE, floor_textured=False)
    vision = Vision()
    set_up(vision, {}, 0, 0, World(goal=Goal((6.0, 0.0))))
    x, dt_ns = -3.6, 50_000_000
    for k in range(81):
        pose = np.array([x, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0])
        image = caster.render(scene, (x, 0.0, 0.4), 0.0)
        out = vision.step(k * dt_ns, dt_ns, {"image": image, "body_pose": pose})
        x += float(out["command"][0]) * dt_ns / 1e9
    assert int(out["phase"]) == 1 and float(out["command"][1]) < 0  # rotating right
    assert float(out["gamma_mean"]) < -np.radians(5)
    assert x == pytest.approx(-3.6 + 0.2 * 4.0)
