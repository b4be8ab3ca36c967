"""The vision block as a co-simulation component: fisheye frame + body pose -> walking command.

Pipeline (Meyer et al. 2016, sec. 2.3): :class:`~components.vision.retina.Retina` (remap,
Gaussian acceptance, 116 x 116 receptors) -> :class:`~components.vision.emd.EMDArray`
(high-pass, horizontal/vertical EMDs, mu_r) -> :class:`~components.vision.controller.
DirectionController` (COMANV, CAD_fov, CAN, W, gamma) -> :class:`~components.vision.controller.
ActiveGaze` (translation/rotation phases). Every stage is plain numpy/OpenCV and works on
recorded or real camera frames; this class only adapts it to :class:`components.sdk.protocol.
Component`.

Ports:

* input ``image``: fisheye frame (H, W) (green channel), lens model
  :class:`components.lens.EquisolidLens` (``lens_width``, ``lens_height``, ``lens_fov_deg``).
  The block works in 10-bit counts (0..1023, what the renderer writes): a uint16 frame's counts
  are scaled by 1023 / (2^``bit_depth`` - 1) (1 at the default 10 bits), a uint8 frame's by
  1023 / 255, then by ``intensity_scale`` (:func:`intensity_factors`). The retina is linear,
  so the factor is applied to the receptor signals.
* input ``body_pose``: [x, y, z, qx, qy, qz, qw] of the body in the world frame; its yaw is
  the heading that alpha and the rotation phase refer to (the camera yaws with the body).
* output ``command``: [forward speed v [m/s], turn rate omega [rad/s], + = counter-clockwise
  (left)], the walking command the walknet controller consumes.

The camera's period is the first step's ``dt`` (the period in a co-simulation) or given by
:meth:`Vision.set_period` (the free-running block, which measures its camera's period). With
``emd_rate`` ``paper`` (default) the block runs the paper's 20 Hz model whatever that period:
the frames nearest a 50 ms grid, the filters discretised for 50 ms, the active gaze counting
20 Hz frames (``translation_s`` and ``averaging_s`` as frames at 50 ms, :func:`frames_at`: 80
and 60), the frames between repeating the outputs; a camera slower than 20 Hz is refused
(:mod:`components.vision.rate`). With ``camera`` the filters are discretised for each step's
``dt`` and the gaze counts frames at the camera's period.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from components.lens import EquisolidLens
from components.sdk.protocol import (
    NS_PER_S,
    Causality,
    Component,
    ComponentDescription,
    Variable,
)
from components.vision.controller import (
    AVERAGINGS,
    CAD_READINGS,
    COMANV_AZIMUTHS,
    GOAL_OUTSIDE_VIEW,
    NORMALISATIONS,
    REDUCTIONS,
    ActiveGaze,
    ControllerConfig,
    DirectionController,
    GazeConfig,
)
from components.vision.emd import DISCRETISATIONS, NEARNESS_TRANSFORMS, EMDArray, EMDConfig
from components.vision.rate import (
    EMD_RATES,
    MODEL_PERIOD_NS,
    SLOWEST_PERIOD_NS,
    Grid,
    rate_line,
    refusal,
)
from components.vision.retina import Retina, RetinaConfig
from components.vision.true_nearness import TrueNearness
from components.world import goal_direction, quaternion_matrix, yaw_from_pose

PERIOD_NS = 50_000_000
#: what the controller steers by (``nearness_source``)
NEARNESS_SOURCES = ("emd", "true_nearness", "true_flow")
#: median CAN_EMD / CAN_true on the single cylinder's head-on walk, 3.5-1.5 m from its centre,
#: with the default readings (``python experiments/true_source_scale.py``; README, "Swapping
#: the front end"): 154.3 for 1/d (149-175 in every 0.5 m band), 2166 for the flow (4411 at
#: 3.5-3 m down to 1531 at 2-1.5 m: the ideal flow's CAN grows faster on approach)
TRUE_NEARNESS_SCALE = 154.0
TRUE_FLOW_SCALE = 2170.0

#: (name, dtype, default, unit, description) of every parameter.
PARAMETERS: tuple[tuple[str, str, Any, str, str], ...] = (
    ("gain", "float64", 1.0, "1", "g of the weighting function W (eq. 6)"),
    ("threshold", "float64", 12.0, "1", "n0 of W (eq. 6), in mu_r units ((10-bit counts)^2)"),
    (
        "comanv_reduction",
        "str",
        "mean",
        "1",
        "eq. 2 over azimuth: 'mean' (1/n, paper, default; n0 = 12 at 2-3 m) or 'sum' (x n)",
    ),
    (
        "cad_reading",
        "str",
        "opposite_scaled",
        "1",
        "eq. 3: 'negated_scaled' (-psi 2pi/theta), 'opposite_scaled' (wrap(psi+pi) theta/2pi), "
        "'opposite' (wrap(psi+pi))",
    ),
    (
        "comanv_azimuth",
        "str",
        "stretched",
        "1",
        "eq. 2's angle of each receptor column: 'camera' (its azimuth) or 'stretched' "
        "(azimuth x 2pi/theta, the field of view spread over a full circle)",
    ),
    (
        "nearness_transform",
        "str",
        "sqrt",
        "1",
        "local nearness from the EMD outputs: 'sqrt' (eq. 1) or 'log1p' (log(1 + h^2 + v^2))",
    ),
    (
        "nearness_normalisation",
        "str",
        "none",
        "1",
        "per-frame normalisation of the elevation-mean nearness before eq. 2: 'none' or "
        "'minmax' (onto [0, 1]; CAN then in [0, 1])",
    ),
    (
        "goal_outside_view",
        "str",
        "can_zero",
        "1",
        "goal outside the array's view: 'can_zero' (CAN = 0, gamma = alpha; paper) or "
        "'keep_can' (CAN as measured)",
    ),
    (
        "nearness_source",
        "str",
        "emd",
        "1",
        "what the controller steers by: 'emd' (the EMD map, eq. 1), 'true_nearness' (1/d of the "
        "renderer's distance image on the receptor grid) or 'true_flow' (ideal translational "
        "optic-flow magnitude); the true sources add the inputs distance and camera_pose",
    ),
    (
        "true_nearness_scale",
        "float64",
        TRUE_NEARNESS_SCALE,
        "counts^2 m",
        "true_nearness: factor on 1/d [1/m] that puts CAN on the EMD map's scale (README)",
    ),
    (
        "true_flow_scale",
        "float64",
        TRUE_FLOW_SCALE,
        "counts^2 s",
        "true_flow: factor on the flow magnitude [rad/s] that puts CAN on the EMD map's scale",
    ),
    (
        "true_exclude_floor",
        "bool",
        True,
        "1",
        "true sources: leave the floor out (the paper's untextured floor shows no motion)",
    ),
    (
        "averaging",
        "str",
        "comanv",
        "1",
        "what the last averaging_frames average: 'gamma_circular', 'gamma_arithmetic', 'comanv'",
    ),
    (
        "filters",
        "str",
        "zoh",
        "1",
        "EMD filter discretisation: 'zoh' (exact step-invariant) or 'recursive' (tau/(tau+dt))",
    ),
    (
        "emd_rate",
        "str",
        "paper",
        "1",
        "'paper': the 20 Hz EMD on the frames nearest a 50 ms grid (a faster camera's others "
        "repeat the outputs; a slower camera refused), 'camera': the EMD at every frame",
    ),
    ("tau_hp", "float64", 0.020, "s", "time constant of the photoreceptor high-pass"),
    ("tau_lp", "float64", 0.035, "s", "time constant of the EMD delay low-pass"),
    ("forward_speed", "float64", 0.2, "m/s", "walking speed in the translation phase"),
    ("translation_s", "float64", 4.0, "s", "length of a translation phase (paper: 4 s)"),
    (
        "averaging_s",
        "float64",
        3.0,
        "s",
        "the last part of a translation averaged into the rotation target (paper: 3 s)",
    ),
    (
        "translation_frames",
        "int64",
        0,
        "1",
        "frames per translation phase; 0: translation_s at the block's period (80 at 20 Hz)",
    ),
    (
        "averaging_frames",
        "int64",
        0,
        "1",
        "last frames of a translation averaged into gamma; 0: averaging_s at the block's period",
    ),
    ("receptor_spacing_deg", "float64", 1.5, "deg", "interommatidial angle"),
    ("acceptance_deg", "float64", 1.64, "deg", "acceptance angle (Gaussian FWHM)"),
    ("n_receptors", "int64", 116, "1", "receptors per row and column (array covers n*spacing)"),
    ("remap_oversample", "int64", 3, "1", "intermediate remap samples per receptor spacing"),
    ("lens_width", "int64", 400, "px", "fisheye image width"),
    ("lens_height", "int64", 400, "px", "fisheye image height"),
    ("lens_fov_deg", "float64", 192.0, "deg", "equisolid lens field of view (image circle)"),
    (
        "bit_depth",
        "int64",
        10,
        "bit",
        "significant bits of a uint16 frame: its counts x 1023/(2^bit_depth - 1) become 10-bit "
        "counts (10: the renderer's counts, as they are); a uint8 frame is x 1023/255",
    ),
    ("intensity_scale", "float64", 1.0, "1", "a further factor on the 10-bit counts"),
    ("turn_gain", "float64", 2.0, "1/s", "rotation phase: turn rate per rad of yaw error"),
    ("max_turn_rate", "float64", 0.4, "rad/s", "rotation phase: turn rate limit"),
    ("centre_tolerance_deg", "float64", 2.0, "deg", "rotation ends when |yaw error| < this"),
)

SCALAR_OUTPUTS: tuple[tuple[str, str, str], ...] = (
    ("gamma", "rad", "heading direction gamma of this frame (eq. 5), + left"),
    ("gamma_mean", "rad", "average heading of the last averaging window (the rotation target)"),
    ("cad", "rad", "collision avoidance direction CAD_fov (eq. 3), + left"),
    ("can", "1", "collision avoidance necessity used in eq. 5 (0 if goal outside view)"),
    ("can_measured", "1", "|COMANV| before the goal-outside-view rule"),
    ("w", "1", "weight W(CAN) (eq. 6)"),
    ("alpha", "rad", "goal direction relative to the body heading, + left"),
)


#: uint8 and uint16 frames carry counts; the factors below make 10-bit counts of them
IMAGE_DTYPES = ("uint8", "uint16")


def intensity_factors(parameters: Mapping[str, Any]) -> dict[str, float]:
    """``{frame dtype: factor}`` from a frame's counts to the block's 10-bit counts, times
    ``intensity_scale``: uint8 x 1023/255, uint16 x 1023/(2^bit_depth - 1) (exactly 1.0 at
    10 bits and ``intensity_scale`` 1, so the renderer's frames are used as they are)."""
    scale = float(parameters.get("intensity_scale", 1.0))
    bits = int(parameters.get("bit_depth", 10))
    return {"uint8": scale * (1023.0 / 255.0), "uint16": scale * (1023.0 / (2**bits - 1))}


def frames_at(seconds: float, period_ns: int) -> int:
    """``seconds`` [s] as a whole number of frames of ``period_ns`` [ns], rounded to nearest
    (in integer nanoseconds: 4.0 s at 50 ms is exactly 80); at least 1."""
    duration_ns = round(float(seconds) * NS_PER_S)
    return max(1, (2 * duration_ns + period_ns) // (2 * period_ns))


class Vision(Component):
    """Insect-inspired visual collision avoidance (Meyer et al. 2016), see the module doc."""

    PARAMETER_CHOICES = {
        "comanv_reduction": REDUCTIONS,
        "cad_reading": CAD_READINGS,
        "averaging": AVERAGINGS,
        "filters": DISCRETISATIONS,
        "comanv_azimuth": COMANV_AZIMUTHS,
        "nearness_transform": NEARNESS_TRANSFORMS,
        "nearness_normalisation": NORMALISATIONS,
        "nearness_source": NEARNESS_SOURCES,
        "goal_outside_view": GOAL_OUTSIDE_VIEW,
        "emd_rate": EMD_RATES,
    }
    #: the frames' intensity conversion, for a host that has only the class (the free-running
    #: block's start line); the module's function of the same name
    intensity_factors = staticmethod(intensity_factors)

    @classmethod
    def rate_line(cls, parameters: Mapping[str, Any]) -> str:
        """What the block does with the camera's rate, one line (the free-running start
        line; :func:`components.vision.rate.rate_line`)."""
        return rate_line(parameters, cls)

    @classmethod
    def check_parameters(cls, parameters: Mapping[str, Any]) -> list[str]:
        problems = super().check_parameters(parameters)
        if not problems:  # the configurations check their own ranges
            try:
                _configs(parameters)
            except ValueError as error:
                problems.append(str(error))
        return problems

    @classmethod
    def describe(cls, parameters: Mapping[str, Any] | None = None) -> ComponentDescription:
        given = dict(parameters or {})
        defaults = {name: default for name, _, default, _, _ in PARAMETERS}
        width = int(given.get("lens_width", defaults["lens_width"]))
        height = int(given.get("lens_height", defaults["lens_height"]))
        n = int(given.get("n_receptors", defaults["n_receptors"]))
        variables = [
            Variable(name, Causality.PARAMETER, dtype, (), unit, default, text)
            for name, dtype, default, unit, text in PARAMETERS
        ]
        variables += [
            Variable(
                "image",
                Causality.INPUT,
                "uint16",
                (height, width),
                "1",
                0,
                "equisolid fisheye frame, 10-bit counts, row 0 = top, column 0 = left",
                kind="image",
            ),
            Variable(
                "body_pose",
                Causality.INPUT,
                "float64",
                (7,),
                "m, 1",
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                "body pose [x, y, z, qx, qy, qz, qw] in the world frame",
                kind="pose",
            ),
            Variable(
                "command",
                Causality.OUTPUT,
                "float64",
                (2,),
                "m/s, rad/s",
                [0.0, 0.0],
                "walking command [forward speed, turn rate (+ counter-clockwise)] for walknet",
            ),
        ]
        variables += [
            Variable(name, Causality.OUTPUT, "float64", (), unit, 0.0, text)
            for name, unit, text in SCALAR_OUTPUTS
        ]
        variables += [
            Variable(
                "comanv",
                Causality.OUTPUT,
                "float64",
                (2,),
                "1",
                [0.0, 0.0],
                "COMANV (eq. 2) [x forward, y left] in mu_r units",
            ),
            Variable(
                "nearness",
                Causality.OUTPUT,
                "float32",
                (n, n),
                "1",
                0.0,
                "mu_r map (eq. 1), row 0 = top elevation, column 0 = left azimuth",
                kind="image",
            ),
            Variable("phase", Causality.OUTPUT, "int32", (), "1", 0, "0 translation, 1 rotation"),
        ]
        if given.get("nearness_source", "emd") != "emd":  # the true front ends' inputs
            variables += [
                Variable(
                    "distance",
                    Causality.INPUT,
                    "float32",
                    (height, width),
                    "m",
                    0.0,
                    "distance along each fisheye pixel's ray (renderer.distance); 0 = no hit",
                    kind="image",
                ),
                Variable(
                    "camera_pose",
                    Causality.INPUT,
                    "float64",
                    (7,),
                    "m, 1",
                    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                    "camera pose [x, y, z, qx, qy, qz, qw] in the world frame",
                    kind="pose",
                ),
            ]
        return ComponentDescription(
            name="vision",
            variables=tuple(variables),
            period_ns=PERIOD_NS,
            feedthrough=True,
            description="EMD-based visual collision avoidance and active gaze (Meyer et al. 2016)",
        )

    def setup(
        self,
        parameters: Mapping[str, Any],
        seed: int,
        start_ns: int,
        world: Any = None,
    ) -> Mapping[str, Any] | None:
        p = parameters  # checked by the host, _configs' ranges included (check_parameters)
        self.params = p
        configs = _configs(p)
        self.lens = configs.lens
        self.retina = Retina(self.lens, configs.retina)
        n = configs.retina.n_receptors
        self.emd = EMDArray((n, n), configs.emd)
        self.controller = DirectionController(self.retina.azimuth, configs.controller)
        self.gaze = ActiveGaze(configs.gaze, self.controller)
        self._factors = intensity_factors(p)
        self._gaze_times = (float(p["translation_s"]), float(p["averaging_s"]))
        self._gaze_frames = (int(p["translation_frames"]), int(p["averaging_frames"]))
        self.period_ns: int | None = None  # set by set_period or the first step's dt
        self.emd_rate = p["emd_rate"]
        self._grid = Grid()
        self._held: dict[str, Any] = {}
        self._previous: tuple[int, np.ndarray] | None = (
            None  # (t [ns], receptors) of the last frame
        )
        goal = getattr(world, "goal", None) if world is not None else None
        self.goal_xy = None if goal is None else tuple(float(c) for c in goal.position[:2])
        self._scaled = np.empty((n, n), np.float32)
        self.source = p["nearness_source"]
        self.true = None if self.source == "emd" else TrueNearness(self.lens, configs.retina)
        self.true_scale = float(
            p["true_flow_scale"] if self.source == "true_flow" else p["true_nearness_scale"]
        )
        self.exclude_floor = bool(p["true_exclude_floor"])
        self._previous_camera: np.ndarray | None = None
        return None

    def _true_map(self, inputs: Mapping[str, np.ndarray], dt: float) -> np.ndarray:
        """The true front end's map (n, n) float32 in mu_r units: scale x 1/d, or scale x the
        ideal translational flow magnitude |T - (T.r) r| / d [rad/s] with the camera's
        translation T [m/s, camera frame] since the previous frame (0 on the first frame)."""
        camera = np.asarray(inputs["camera_pose"], dtype=np.float64)
        true = self.true.nearness(
            inputs["distance"], camera_z=float(camera[2]), exclude_floor=self.exclude_floor
        )
        if self.source == "true_flow":
            previous = camera if self._previous_camera is None else self._previous_camera
            velocity = quaternion_matrix(camera[3:]).T @ ((camera[:3] - previous[:3]) / dt)
            true = self.true.flow_magnitude(true, velocity, 0.0)
            self._previous_camera = camera
        np.multiply(true, self.true_scale, out=self._scaled, casting="same_kind")
        return self._scaled

    def set_period(self, period_ns: int) -> None:
        """The camera's frame period [ns]. ``emd_rate`` ``paper``: the 20 Hz model's grid takes
        the frames nearest its points (:class:`components.vision.rate.Grid`), a period above
        ``SLOWEST_PERIOD_NS`` is refused (``ValueError`` naming the rate factor), and the
        active gaze's frame counts are at 20 Hz; ``camera``: they are at this period. Explicit
        ``*_frames`` parameters stay. A translation under way keeps the frames it has walked
        and ends at the new count (at once if already past it)."""
        self.period_ns = int(period_ns)
        gaze_period = self.period_ns
        if self.emd_rate == "paper":
            if self.period_ns > SLOWEST_PERIOD_NS:
                raise ValueError(refusal(self.period_ns, type(self)))
            self._grid.period_ns = self.period_ns
            gaze_period = MODEL_PERIOD_NS
        translation, averaging = self._gaze_frames
        translation = translation or frames_at(self._gaze_times[0], gaze_period)
        averaging = min(averaging or frames_at(self._gaze_times[1], gaze_period), translation)
        self.gaze.set_frames(translation, averaging)

    def step(self, t_ns: int, dt_ns: int, inputs: Mapping[str, np.ndarray]) -> Mapping[str, Any]:
        if self.period_ns is None:
            self.set_period(dt_ns)
        if self.emd_rate == "camera":
            if self.true is not None:
                return self._decide(self._true_map(inputs, dt_ns / NS_PER_S), inputs)
            return self._decide(self.emd.step(self._receptors(inputs), dt_ns / NS_PER_S), inputs)
        steps, scale = self._grid.take(t_ns)
        if steps == 0:  # not the frame nearest a grid point: the last outputs again
            return {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in self._held.items()}
        dt = steps * MODEL_PERIOD_NS / NS_PER_S
        if self.true is not None:
            nearness = self._true_map(inputs, dt)
        else:
            nearness = self.emd.step(self._receptors(inputs), dt, scale)
        self._held = self._decide(nearness, inputs)
        return self._held

    def _receptors(self, inputs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The frame's receptor signals in 10-bit counts (a buffer, overwritten next frame)."""
        image = np.asarray(inputs["image"])
        factor = self._factors.get(image.dtype.name)
        if factor is None:
            raise ValueError(f"image: {image.dtype} frames are not counts (uint8 or uint16 only)")
        receptors = self.retina(image)
        if factor != 1.0:
            np.multiply(receptors, factor, out=self._scaled)
            receptors = self._scaled
        return receptors

    def _decide(self, nearness: np.ndarray, inputs: Mapping[str, np.ndarray]) -> dict[str, Any]:
        """The controller and the active gaze on one nearness map; every output."""
        pose = np.asarray(inputs["body_pose"], dtype=np.float64)
        alpha = goal_direction(pose, self.goal_xy)
        heading = self.controller(nearness, alpha)
        forward, turn, phase = self.gaze.step(heading, yaw_from_pose(pose))
        f64 = np.float64
        return {
            "command": np.array([forward, turn], f64),
            "gamma": f64(heading.gamma),
            "gamma_mean": f64(self.gaze.gamma_mean),
            "cad": f64(heading.cad),
            "can": f64(heading.can),
            "can_measured": f64(heading.can_measured),
            "w": f64(heading.w),
            "alpha": f64(heading.alpha),
            "comanv": np.array(heading.comanv, f64),
            "nearness": nearness.copy(),
            "phase": np.int32(phase),
        }


@dataclass(frozen=True)
class _Configs:
    lens: EquisolidLens
    retina: RetinaConfig
    emd: EMDConfig
    controller: ControllerConfig
    gaze: GazeConfig


def _configs(p: Mapping[str, Any]) -> _Configs:
    """The stages' configurations from the (resolved) parameters; each checks its ranges."""
    for name in ("true_nearness_scale", "true_flow_scale", "translation_s", "averaging_s"):
        if not (math.isfinite(p[name]) and p[name] > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {p[name]!r}")
    if p["averaging_s"] > p["translation_s"]:
        raise ValueError("averaging_s must be <= translation_s")
    for name in ("translation_frames", "averaging_frames"):
        if p[name] < 0:
            raise ValueError(f"{name} must be >= 0 (0: from the seconds), got {p[name]}")
    if not 1 <= p["bit_depth"] <= 16:
        raise ValueError(f"bit_depth must be in 1..16, got {p['bit_depth']}")
    if not (math.isfinite(p["intensity_scale"]) and p["intensity_scale"] > 0):
        raise ValueError(f"intensity_scale must be a finite number > 0, got {p['intensity_scale']}")
    # the frame counts at the description's period (set_period recomputes them)
    translation = p["translation_frames"] or frames_at(p["translation_s"], PERIOD_NS)
    averaging = p["averaging_frames"] or min(frames_at(p["averaging_s"], PERIOD_NS), translation)
    retina = RetinaConfig(
        n_receptors=p["n_receptors"],
        spacing_deg=p["receptor_spacing_deg"],
        acceptance_deg=p["acceptance_deg"],
        oversample=p["remap_oversample"],
    )
    return _Configs(
        lens=EquisolidLens(p["lens_width"], p["lens_height"], p["lens_fov_deg"]),
        retina=retina,
        emd=EMDConfig(p["tau_hp"], p["tau_lp"], p["filters"], p["nearness_transform"]),
        controller=ControllerConfig(
            gain=p["gain"],
            threshold=p["threshold"],
            fov=math.radians(retina.fov_deg),
            reduction=p["comanv_reduction"],
            cad_reading=p["cad_reading"],
            comanv_azimuth=p["comanv_azimuth"],
            normalisation=p["nearness_normalisation"],
            goal_outside_view=p["goal_outside_view"],
        ),
        gaze=GazeConfig(
            forward_speed=p["forward_speed"],
            translation_frames=translation,
            averaging_frames=averaging,
            turn_gain=p["turn_gain"],
            max_turn_rate=p["max_turn_rate"],
            centre_tolerance=math.radians(p["centre_tolerance_deg"]),
            averaging=p["averaging"],
        ),
    )
