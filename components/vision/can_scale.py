"""Measure the absolute scale of CAN (DESIGN.md section 6) with the analytic ray caster.

Scene: the paper's single-cylinder arena (box 14 x 14 x 10 m, cylinder r = 1 m, h = 10 m at
the centre), solid plane-wave texture at ``frequency`` cycles/m (the renderer's default world
texture is 2.0) with the renderer's intensity statistics (mean 511.5, standard deviation
0.2 * 1023 = 204.6 counts at contrast 1). The camera (0.4 m high, level) walks straight at the
cylinder centre at 0.2 m/s, one frame every 50 ms, through the whole vision pipeline (retina,
EMDs, eq. 2-4); CAN is averaged over the last ``average`` frames before it reaches each
distance (from the cylinder centre).

Run: ``python -m components.vision.can_scale`` (about a minute on one core). CAN scales with
the intensity variance, so CAN / std^2 is printed too.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from components.lens import EquisolidLens
from components.vision.controller import ControllerConfig, DirectionController
from components.vision.emd import EMDArray, EMDConfig
from components.vision.retina import Retina
from components.vision.synthetic import FisheyeRayCaster, Scene, SolidTexture

RENDERER_STD = 0.2 * 1023.0
RENDERER_MEAN = 0.5 * 1023.0


#: the eq. 1-2 options compared by :func:`measure_options`: name -> (nearness transform,
#: normalisation, eq. 2 azimuths)
OPTIONS: dict[str, tuple[str, str, str]] = {
    "sqrt, none, camera": ("sqrt", "none", "camera"),
    "sqrt, none, stretched": ("sqrt", "none", "stretched"),
    "log1p, none, stretched": ("log1p", "none", "stretched"),
    "sqrt, minmax, stretched": ("sqrt", "minmax", "stretched"),
    "log1p, minmax, stretched": ("log1p", "minmax", "stretched"),
}


def measure_can(
    distances: tuple[float, ...] = (5.0, 4.0, 3.0, 2.0, 1.5),
    frequency: float = 2.0,
    octaves: int = 3,
    floor_textured: bool = True,
    speed: float = 0.2,
    dt: float = 0.05,
    settle: int = 8,
    average: int = 12,
    supersample: int = 2,
    seed: int = 0,
    caster: FisheyeRayCaster | None = None,
    readings: dict[str, tuple[str, ControllerConfig]] | None = None,
) -> dict[str, np.ndarray]:
    """CAN per distance [m from the cylinder centre] for several readings.

    ``readings`` maps a name to (the EMDs' nearness transform, the controller's configuration);
    by default the two eq. 2 reductions, ``"sum"`` and ``"mean"``, of eq. 1. Returns
    ``{"distance", <name>..., "cad"}``: for each distance, the mean over ``average`` frames
    (after ``settle`` warm-up frames) of each reading's CAN, and of the last reading's CAD_fov
    [rad].
    """
    lens = EquisolidLens()
    caster = caster if caster is not None else FisheyeRayCaster(lens, supersample)
    texture = SolidTexture(frequency, octaves, seed, RENDERER_MEAN, RENDERER_STD)
    scene = Scene.room(cylinders=[(0.0, 0.0, 1.0, 10.0)], texture=texture)
    scene.floor_textured = floor_textured
    retina = Retina(lens)
    if readings is None:
        readings = {name: ("sqrt", ControllerConfig(reduction=name)) for name in ("sum", "mean")}
    controllers = {
        name: DirectionController(retina.azimuth, config) for name, (_, config) in readings.items()
    }
    transforms = {transform for transform, _ in readings.values()}
    n = retina.config.n_receptors
    out: dict[str, list[float]] = {"distance": [], "cad": [], **{name: [] for name in readings}}
    for distance in distances:
        emds = {t: EMDArray((n, n), EMDConfig(nearness_transform=t)) for t in transforms}
        frames = settle + average
        values: dict[str, list[float]] = {"cad": [], **{name: [] for name in readings}}
        for k in range(frames):
            x = -distance - speed * dt * (frames - 1 - k)
            receptors = retina(caster.render(scene, (x, 0.0, 0.4), 0.0))
            maps = {t: emd.step(receptors, dt) for t, emd in emds.items()}
            if k >= settle:
                for name, controller in controllers.items():
                    heading = controller(maps[readings[name][0]], 0.0)
                    values[name].append(heading.can_measured)
                values["cad"].append(heading.cad)
        out["distance"].append(distance)
        for name, series in values.items():
            out[name].append(float(np.mean(series)))
    return {k: np.asarray(v) for k, v in out.items()}


def measure_options(caster: FisheyeRayCaster, frequency: float, octaves: int) -> None:
    """Print CAN per distance for each of :data:`OPTIONS` (floor untextured, ``"mean"``,
    ``opposite_scaled``): what each option does to the CAN scale, hence to n0."""
    readings = {
        name: (
            transform,
            ControllerConfig(normalisation=normalisation, comanv_azimuth=azimuth),
        )
        for name, (transform, normalisation, azimuth) in OPTIONS.items()
    }
    result = measure_can(
        frequency=frequency, octaves=octaves, floor_textured=False, caster=caster, readings=readings
    )
    print(
        "CAN ('mean') of the eq. 1-2 options, floor untextured (transform, normalisation, azimuths)"
    )
    print("  distance [m] " + "".join(f"{name:>27s}" for name in OPTIONS))
    for index, distance in enumerate(result["distance"]):
        print(f"  {distance:12.2f} " + "".join(f"{result[n][index]:27.4f}" for n in OPTIONS))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frequency", type=float, default=2.0, help="texture cycles/m")
    parser.add_argument("--octaves", type=int, default=3)
    parser.add_argument("--supersample", type=int, default=2)
    parser.add_argument(
        "--options", action="store_true", help="compare the eq. 1-2 options (OPTIONS) instead"
    )
    args = parser.parse_args()
    caster = FisheyeRayCaster(EquisolidLens(), args.supersample)
    print(
        f"texture {args.frequency} cycles/m, {args.octaves} octaves, std {RENDERER_STD:.1f} "
        f"counts; camera 0.4 m high, 0.2 m/s, 20 Hz"
    )
    if args.options:
        measure_options(caster, args.frequency, args.octaves)
        return
    for floor in (True, False):
        result = measure_can(
            frequency=args.frequency,
            octaves=args.octaves,
            floor_textured=floor,
            caster=caster,
        )
        print(f"floor textured: {floor}")
        print("  distance [m]   CAN sum   CAN mean   CAN sum / std^2   CAD [deg]")
        for d, s, m, c in zip(
            result["distance"], result["sum"], result["mean"], result["cad"], strict=True
        ):
            print(
                f"  {d:12.2f} {s:9.3f} {m:10.4f} {s / RENDERER_STD**2:17.3e} "
                f"{math.degrees(c):10.1f}"
            )


if __name__ == "__main__":
    main()
