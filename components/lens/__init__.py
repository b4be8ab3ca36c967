"""The camera's lens, shared by the renderer (fisheye images) and the vision block (its remap).

The model is :mod:`components.lens.model`: an equisolid fisheye (r = 2 f sin(theta / 2)) and the
direction of a pixel or an (azimuth, elevation) pair.
"""

from components.lens.model import EquisolidLens, direction_from_angles

__all__ = ["EquisolidLens", "direction_from_angles"]
