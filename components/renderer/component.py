"""The renderer component: camera pose in, 10-bit equisolid fisheye image (green channel) and a
per-pixel distance image out, rendered with OpenGL (see :mod:`components.renderer.engine`).

Camera frame (as in :mod:`components.lens`): x = optical axis forward, y left, z up. The pose
input is the camera's pose in the world frame, ``[x, y, z, qx, qy, qz, qw]`` (metres, unit
quaternion, scalar last). The image at time t is the view from the pose at t (feedthrough).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from components.lens import EquisolidLens
from components.renderer.engine import FISHEYE_PASSES, EngineOptions, FisheyeEngine
from components.renderer.scene import SceneOptions, build_scene
from components.renderer.textures import NoiseSpec, TextureCache
from components.sdk.protocol import (
    Causality,
    Component,
    ComponentDescription,
    Variable,
)

DEFAULT_PERIOD_NS = 50_000_000  # 20 Hz (paper)
DEFAULT_CAMERA_POSE = (0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 1.0)

_P = Causality.PARAMETER

#: (name, dtype, default, unit, description) of every parameter
PARAMETERS: tuple[tuple[str, str, Any, str, str], ...] = (
    ("width", "int64", 400, "px", "image width"),
    ("height", "int64", 400, "px", "image height"),
    ("fov_deg", "float64", 192.0, "deg", "field of view (horizontal and vertical), equisolid"),
    ("cube_face_px", "int64", 192, "px", "texels across a full cube-map face (90 deg)"),
    ("max_distance", "float64", 1000.0, "m", "every surface closer than this is drawn"),
    ("near_clip", "float64", 0.02, "m", "near clip distance along each cube face's axis"),
    (
        "anisotropy",
        "float64",
        0.0,
        "1",
        "max anisotropic texture filtering; 1 = trilinear, 0 = auto (16 on a GPU, 1 on llvmpipe)",
    ),
    ("sky_intensity", "float64", 0.5, "1", "intensity [0..1] where no surface is hit"),
    ("texels_per_m", "float64", 64.0, "1/m", "texture density on surfaces"),
    ("fisheye_pass", "str", "auto", "1", "auto | gl | cpu (cv2.remap of the read-back atlas)"),
    ("texture_cache", "str", "", "1", "texture cache folder; '' = ~/.cache/hector-cosim, 'none'"),
    ("egl_device", "int64", 0, "1", "EGL device index (0 = first)"),
    ("libegl", "str", "", "1", "EGL library to load ('' = system libEGL.so.1)"),
)


def _image_size(parameters: Mapping[str, Any] | None) -> tuple[int, int]:
    parameters = parameters or {}
    size = []
    for name in ("width", "height"):
        value = parameters.get(name, 400)
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise ValueError(f"parameter {name!r} must be an integer number of pixels")
        if value != int(value) or not 8 <= int(value) <= 8192:
            raise ValueError(f"parameter {name!r} must be an integer in 8..8192, got {value!r}")
        size.append(int(value))
    return size[0], size[1]


class Renderer(Component):
    """Equisolid fisheye camera rendering the scenario's world with OpenGL.

    Outputs ``image`` (height, width) uint16: green channel in 10-bit units 0..1023 (0 outside
    the image circle), and ``distance`` (height, width) float32: distance [m] from the camera
    to the surface seen by each pixel, along the pixel's ray (0 outside the image circle and
    where nothing is hit within ``max_distance``).
    """

    PARAMETER_CHOICES = {"fisheye_pass": FISHEYE_PASSES}

    @classmethod
    def check_parameters(cls, parameters: Mapping[str, Any]) -> list[str]:
        return parameter_problems(parameters)

    def __init__(self) -> None:
        self.engine: FisheyeEngine | None = None
        self.lens: EquisolidLens | None = None

    @classmethod
    def describe(cls, parameters: Mapping[str, Any] | None = None) -> ComponentDescription:
        width, height = _image_size(parameters)
        variables = [
            Variable(name, _P, dtype, (), unit, default, description)
            for name, dtype, default, unit, description in PARAMETERS
        ]
        variables += [
            Variable(
                "camera_pose",
                Causality.INPUT,
                "float64",
                (7,),
                "m, 1",
                list(DEFAULT_CAMERA_POSE),
                "camera pose in the world frame: x, y, z [m], qx, qy, qz, qw (camera frame: "
                "x optical axis forward, y left, z up)",
                kind="pose",
            ),
            Variable(
                "image",
                Causality.OUTPUT,
                "uint16",
                (height, width),
                "1",
                np.zeros((height, width), dtype=np.uint16),
                "equisolid fisheye image, green channel, 10-bit (0..1023); row 0 = up, "
                "column 0 = left; 0 outside the image circle",
                kind="image",
            ),
            Variable(
                "distance",
                Causality.OUTPUT,
                "float32",
                (height, width),
                "m",
                np.zeros((height, width), dtype=np.float32),
                "distance along each pixel's ray to the surface it sees; 0 outside the image "
                "circle and where nothing is hit",
                kind="image",
            ),
        ]
        return ComponentDescription(
            name="renderer",
            variables=tuple(variables),
            period_ns=DEFAULT_PERIOD_NS,
            feedthrough=True,
            description="OpenGL equisolid fisheye camera (192 deg, 400 x 400, 10 bit, 20 Hz)",
        )

    def setup(
        self,
        parameters: Mapping[str, Any],
        seed: int,
        start_ns: int,
        world: Any = None,
    ) -> Mapping[str, Any] | None:
        values = parameters  # checked by the host (components.sdk.protocol.host_parameters)
        self.lens = EquisolidLens(values["width"], values["height"], values["fov_deg"])
        cache_setting = values["texture_cache"]
        if cache_setting.lower() == "none":
            cache = TextureCache(None)
        else:
            cache = TextureCache(cache_setting or TextureCache.default_directory())
        scene_options = SceneOptions(
            texels_per_m=values["texels_per_m"],
            ground_half_size_m=values["max_distance"],
        )
        spec = NoiseSpec.from_world_texture(world.texture) if world is not None else NoiseSpec()
        scene = build_scene(world, scene_options, cache, spec)
        engine_options = EngineOptions(
            face_px=values["cube_face_px"],
            near_m=values["near_clip"],
            max_distance_m=values["max_distance"],
            anisotropy=values["anisotropy"],
            sky_intensity=values["sky_intensity"],
            fisheye_pass=values["fisheye_pass"],
        )
        self.terminate()
        self.engine = FisheyeEngine(
            self.lens, scene, engine_options, values["egl_device"], values["libegl"]
        )
        return None

    def step(self, t_ns: int, dt_ns: int, inputs: Mapping[str, np.ndarray]) -> Mapping[str, Any]:
        return self.step_async(t_ns, dt_ns, inputs)()

    def step_async(
        self, t_ns: int, dt_ns: int, inputs: Mapping[str, np.ndarray]
    ) -> Callable[[], Mapping[str, Any]]:
        """Hands the frame's draw calls to the GL driver and returns the function that reads
        the frame back (``image``, ``distance``): in between, the driver renders on its own
        threads while the caller goes on."""
        if self.engine is None:
            raise RuntimeError("Renderer.step called before setup")
        pose = np.asarray(inputs.get("camera_pose", DEFAULT_CAMERA_POSE), dtype=np.float64)
        if pose.shape != (7,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"camera_pose must be 7 finite numbers, got {pose!r}")
        if np.linalg.norm(pose[3:]) < 1e-9:
            raise ValueError("camera_pose quaternion (qx, qy, qz, qw) must not be zero")
        engine = self.engine
        frame = engine.submit(pose[:3], pose[3:])

        def finish() -> Mapping[str, Any]:
            image, distance = engine.finish(frame)
            return {"image": image, "distance": distance}

        return finish

    def render(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Convenience: (image, distance) for one pose ``[x, y, z, qx, qy, qz, qw]``."""
        outputs = self.step(0, DEFAULT_PERIOD_NS, {"camera_pose": np.asarray(pose, float)})
        return outputs["image"], outputs["distance"]

    def terminate(self) -> None:
        if self.engine is not None:
            self.engine.release()
            self.engine = None


def parameter_problems(values: Mapping[str, Any]) -> list[str]:
    """One message per parameter out of its range."""
    problems = []

    def check(name: str, ok: bool, requirement: str) -> None:
        if not ok:
            problems.append(f"parameter {name!r} = {values[name]!r}: {requirement}")

    check("fov_deg", 0.0 < values["fov_deg"] < 360.0, "must be in (0, 360) degrees")
    check("cube_face_px", 16 <= values["cube_face_px"] <= 4096, "must be in 16..4096")
    check("near_clip", values["near_clip"] > 0.0, "must be > 0 m")
    check(
        "max_distance",
        math.isfinite(values["max_distance"]) and values["max_distance"] > values["near_clip"],
        "must be finite and larger than near_clip",
    )
    check(
        "anisotropy",
        values["anisotropy"] == 0.0 or 1.0 <= values["anisotropy"] <= 16.0,
        "must be 0 (auto) or in 1..16",
    )
    check("sky_intensity", 0.0 <= values["sky_intensity"] <= 1.0, "must be in 0..1")
    check("texels_per_m", 1.0 <= values["texels_per_m"] <= 1024.0, "must be in 1..1024 per m")
    check("fisheye_pass", values["fisheye_pass"] in FISHEYE_PASSES, f"one of {FISHEYE_PASSES}")
    check("egl_device", values["egl_device"] >= 0, "must be >= 0")
    return problems
