"""Fixtures for the vision tests: lens, analytic fisheye images, a ray caster, a pipeline run."""

from __future__ import annotations

import numpy as np
import pytest

from components.lens import EquisolidLens
from components.vision.controller import ControllerConfig, DirectionController
from components.vision.emd import EMDArray
from components.vision.retina import Retina
from components.vision.synthetic import FisheyeRayCaster

DT = 0.05


@pytest.fixture(scope="session")
def lens():
    return EquisolidLens()


@pytest.fixture(scope="session")
def pixel_angles(lens):
    """(azimuth, elevation, inside) of every fisheye pixel centre [rad], each (H, W)."""
    rows, cols = np.mgrid[0 : lens.height, 0 : lens.width]
    d, inside = lens.unproject(cols, rows)
    azimuth = np.arctan2(d[..., 1], d[..., 0])
    elevation = np.arcsin(np.clip(d[..., 2], -1.0, 1.0))
    return azimuth, elevation, inside


@pytest.fixture(scope="session")
def caster(lens):
    return FisheyeRayCaster(lens)


@pytest.fixture
def run_pipeline(lens, caster):
    """run(scene, xs, ys, yaw=0, z=0.4, average=10, comanv_azimuth="stretched") -> (mean mu
    map, mean COMANV, headings).

    Renders one frame per (x, y) position, runs retina + EMDs + controller ('mean' reading,
    eq. 2 on ``comanv_azimuth``), and averages mu and COMANV over the last ``average`` frames.
    """
    retina = Retina(lens)

    def run(scene, xs, ys, yaw=0.0, z=0.4, average=10, comanv_azimuth="stretched"):
        config = ControllerConfig(reduction="mean", comanv_azimuth=comanv_azimuth)
        controller = DirectionController(retina.azimuth, config)
        emd = EMDArray((retina.config.n_receptors,) * 2)
        maps, headings = [], []
        for x, y in zip(xs, ys, strict=True):
            mu = emd.step(retina(caster.render(scene, (x, y, z), yaw)), DT)
            maps.append(mu.copy())
            headings.append(controller(mu, 0.0))
        comanv = np.mean([h.comanv for h in headings[-average:]], axis=0)
        return np.mean(maps[-average:], axis=0), comanv, headings[-average:]

    return run
