"""Temporal aliasing: a far textured wall under sub-pixel camera motion.

EMDs respond to temporal intensity change that is correlated between neighbouring
photoreceptors, i.e. to image *translation*. A renderer that aliases (texture detail finer than
a pixel, point-sampled) turns a tiny camera motion into a re-sampling of that detail: the image
changes in ways that are not a translation (flicker), and EMDs read that as spurious motion.

Measure: the camera 25 m from a textured wall moves sideways by s pixels' worth (at the image
centre). "change" = mean |I_s - I_0| over the central wall patch; "spurious" = mean
|I_s - I_0 shifted by s px| (the part of the change that the true image motion does not
explain). Bound: for s = 1/4 px, spurious <= 20 % of the change a real 1-pixel motion causes
(measured with mip-maps: ~13 %; the rest is interpolation error of the comparison itself), and
the change grows monotonically with s. Then the frame-to-frame signal is dominated by coherent
motion, so EMD output for sub-pixel-per-frame motion (0.2 m/s at 20 Hz moves a wall 25 m away by
~0.05 px per frame) is motion, not texture flicker. The same scene without mip-maps must
break the bound (measured ~33 %), so the test can fail.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from components.lens import EquisolidLens
from components.renderer.engine import EngineOptions, FisheyeEngine
from components.renderer.scene import SceneOptions, build_scene
from components.renderer.textures import TextureCache
from components.world.reader import parse_world

WALL_DISTANCE = 25.0  # [m]
BOUND = 0.20


@pytest.fixture(scope="module")
def far_wall_scene():
    world, problems = parse_world({"room": {"size": [50, 30, 20]}})
    assert not problems
    return build_scene(world, SceneOptions(texels_per_m=64), TextureCache(None))


def _measure(scene, mipmaps: bool) -> tuple[dict[float, float], dict[float, float]]:
    """(change, spurious) [10-bit units] per sideways shift [px at the image centre]."""
    lens = EquisolidLens()
    pixel_m = WALL_DISTANCE / lens.focal_px  # metres on the wall per central pixel
    engine = FisheyeEngine(lens, scene, EngineOptions(mipmaps=mipmaps))
    try:
        quaternion = np.array([0.0, 0.0, 0.0, 1.0])
        base = np.array([0.0, 0.0, 10.0])
        reference = engine.render(base, quaternion)[0].astype(np.float32)
        cx, cy = (int(round(c)) for c in lens.center_px)
        patch = (slice(cy - 40, cy + 40), slice(cx - 40, cx + 40))  # +-17 deg: the far wall
        rows, columns = np.indices(reference.shape, dtype=np.float32)
        change, spurious = {}, {}
        for shift in (0.125, 0.25, 0.5, 1.0):
            # camera to the left (+y): the wall moves right in the image by `shift` pixels
            image, distance = engine.render(base + [0.0, shift * pixel_m, 0.0], quaternion)
            seen = distance[patch]  # the wall only: 25 m on axis, 25 m / cos(24 deg) at corners
            assert np.all((seen > WALL_DISTANCE - 0.1) & (seen < 27.5))
            image = image.astype(np.float32)
            moved = cv2.remap(reference, columns - shift, rows, cv2.INTER_CUBIC)
            change[shift] = float(np.mean(np.abs(image - reference)[patch]))
            spurious[shift] = float(np.mean(np.abs(image - moved)[patch]))
        return change, spurious
    finally:
        engine.release()


def test_sub_pixel_motion_of_a_far_wall_is_a_translation(far_wall_scene):
    change, spurious = _measure(far_wall_scene, mipmaps=True)
    assert change[1.0] > 10.0  # textured: a real pixel of motion is clearly visible
    assert change[0.125] < change[0.25] < change[0.5] < change[1.0]
    assert spurious[0.25] <= BOUND * change[1.0], (change, spurious)


def test_without_mipmaps_the_same_motion_flickers(far_wall_scene):
    """Control: point-sampling the full-resolution texture breaks the bound."""
    change, spurious = _measure(far_wall_scene, mipmaps=False)
    assert spurious[0.25] > BOUND * change[1.0], (change, spurious)
