"""Stage (c): COMANV, CAD_fov, CAN, W, gamma, alpha (eqs. 2-6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.vision.controller import (
    ControllerConfig,
    DirectionController,
    weight,
)
from components.vision.retina import Retina

AZIMUTH = Retina().azimuth
FOV = math.radians(174.0)


def pose(x=0.0, y=0.0, yaw=0.0):
    return np.array([x, y, 0.3, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def column_map(col, value=50.0):
    mu = np.zeros((116, 116), np.float32)
    mu[:, col] = value
    return mu


@pytest.mark.parametrize("gain", [1.0, 2.0, 10.0])
@pytest.mark.parametrize("threshold", [0.5, 12.0, 20.0])
def test_weight_is_half_at_threshold(gain, threshold):
    assert weight(threshold, threshold, gain) == pytest.approx(0.5)
    assert weight(2 * threshold, threshold, gain) == pytest.approx(1 / (1 + 2.0**-gain))
    assert weight(threshold / 2, threshold, gain) == pytest.approx(1 / (1 + 0.5**-gain))


def test_weight_limits_without_nan():
    assert weight(0.0, 12.0, 1.0) == 0.0
    assert weight(0.0, 0.0, 10.0) == 0.0  # CAN = 0 wins: goal outside view -> gamma = alpha
    assert weight(5.0, 0.0, 1.0) == 1.0
    assert weight(1e30, 1e-3, 10.0) == 1.0
    assert weight(1e-30, 20.0, 10.0) == pytest.approx(0.0, abs=1e-300)
    values = [weight(c, 12.0, 1.0) for c in np.linspace(0.1, 100, 50)]
    assert all(np.isfinite(values)) and np.all(np.diff(values) > 0)


@pytest.mark.parametrize("col", [10, 40, 58, 80, 110])
def test_comanv_and_cad_of_a_single_azimuth(col):
    controller = DirectionController(
        AZIMUTH,
        ControllerConfig(reduction="mean", cad_reading="negated_scaled", comanv_azimuth="camera"),
    )
    phi = AZIMUTH[col]
    result = controller(column_map(col), 0.0)
    assert math.atan2(result.comanv[1], result.comanv[0]) == pytest.approx(phi, abs=1e-6)
    assert result.can_measured == pytest.approx(50.0 / 116, rel=1e-5)
    assert result.cad == pytest.approx(-phi * 2 * math.pi / FOV, abs=1e-5)
    # obstacle to the left (phi > 0) -> turn right (CAD < 0), and vice versa
    assert np.sign(result.cad) == -np.sign(phi)


def test_sum_reading_is_n_times_mean():
    mu = np.random.default_rng(0).uniform(0, 10, (116, 116)).astype(np.float32)
    mean = DirectionController(AZIMUTH, ControllerConfig(reduction="mean"))(mu, 0.0)
    total = DirectionController(AZIMUTH, ControllerConfig(reduction="sum"))(mu, 0.0)
    assert total.can_measured == pytest.approx(116 * mean.can_measured, rel=1e-5)
    assert total.cad == pytest.approx(mean.cad, abs=1e-6)


@pytest.mark.parametrize("alpha_deg", [-80.0, -10.0, 0.0, 35.0, 86.0, 150.0])
def test_gamma_is_alpha_when_can_is_zero(alpha_deg):
    controller = DirectionController(AZIMUTH, ControllerConfig(gain=10.0, threshold=0.0))
    alpha = math.radians(alpha_deg)
    result = controller(np.zeros((116, 116), np.float32), alpha)
    assert result.can == 0.0 and result.w == 0.0
    assert result.gamma == pytest.approx(alpha, abs=1e-12)


def test_gamma_blends_cad_and_alpha():
    controller = DirectionController(AZIMUTH, ControllerConfig(gain=1.0, threshold=12.0))
    mu = column_map(30, value=12.0 * 116)  # CAN = 12 = n0 -> W = 0.5
    alpha = math.radians(20.0)
    result = controller(mu, alpha)
    assert result.w == pytest.approx(0.5, rel=1e-5)
    assert result.gamma == pytest.approx(0.5 * result.cad + 0.5 * alpha, abs=1e-6)


def test_goal_outside_the_field_of_view_sets_can_to_zero():
    controller = DirectionController(AZIMUTH, ControllerConfig(gain=1.0, threshold=1.0))
    mu = column_map(30, value=1000.0)
    inside = controller(mu, math.radians(80.0))
    assert inside.can > 1.0 and inside.w > 0.5
    for alpha_deg in (88.0, -95.0, 179.0):
        outside = controller(mu, math.radians(alpha_deg))
        assert outside.can == 0.0 and outside.w == 0.0
        assert outside.can_measured == pytest.approx(inside.can_measured)
        assert outside.gamma == pytest.approx(math.radians(alpha_deg))


def test_keep_can_leaves_the_avoidance_on_while_the_goal_is_behind():
    config = ControllerConfig(gain=1.0, threshold=1.0, goal_outside_view="keep_can")
    controller = DirectionController(AZIMUTH, config)
    mu = column_map(30, value=1000.0)
    inside = controller(mu, math.radians(80.0))
    outside = controller(mu, math.radians(150.0))
    assert outside.can == pytest.approx(inside.can) and outside.w == pytest.approx(inside.w)
    expected = outside.w * outside.cad + (1 - outside.w) * math.radians(150.0)
    assert outside.gamma == pytest.approx(expected)
    with pytest.raises(ValueError, match="goal_outside_view must be one of"):
        ControllerConfig(goal_outside_view="ignore")


def two_column_map(left_col, right_col, left_value=50.0, right_value=50.0):
    mu = np.zeros((116, 116), np.float32)
    mu[:, left_col] = left_value
    mu[:, right_col] = right_value
    return mu


# columns 38 and 77 sit at +30.0 and -28.5 deg; 38 and 115 - 38 = 77 are mirror images
LEFT, RIGHT = 38, 115 - 38


@pytest.mark.parametrize(
    ("reading", "left_deg", "ahead_deg"),
    [
        ("negated_scaled", -62.07, 0.0),  # -psi * 360 / 174
        ("opposite_scaled", -72.50, 87.0),  # wrap(psi + 180) * 174 / 360
        ("opposite", -150.0, 180.0),  # wrap(psi + 180)
    ],
)
def test_each_eq3_reading_on_left_right_and_symmetric_maps(reading, left_deg, ahead_deg):
    controller = DirectionController(
        AZIMUTH, ControllerConfig(cad_reading=reading, comanv_azimuth="camera")
    )
    phi = math.degrees(AZIMUTH[LEFT])
    assert phi == pytest.approx(30.0, abs=0.76)
    left = controller(column_map(LEFT), 0.0)
    right = controller(column_map(RIGHT), 0.0)
    expected_left = {
        "negated_scaled": -phi * 360 / 174,
        "opposite_scaled": (phi - 180) * 174 / 360,
        "opposite": phi - 180,
    }[reading]
    assert math.degrees(left.cad) == pytest.approx(expected_left, abs=1e-4)
    assert math.degrees(left.cad) == pytest.approx(left_deg, abs=1.6)  # obstacle left: turn right
    phi_right = math.degrees(AZIMUTH[RIGHT])
    expected_right = {
        "negated_scaled": -phi_right * 360 / 174,
        "opposite_scaled": (phi_right + 180) * 174 / 360,
        "opposite": phi_right + 180,
    }[reading]
    assert math.degrees(right.cad) == pytest.approx(expected_right, abs=1e-4)
    assert right.cad > 0  # obstacle right: turn left
    # head-on: a mirror-symmetric map (columns 38 and 77 at +-29.25 deg about the centre)
    symmetric = controller(two_column_map(LEFT, RIGHT), 0.0)
    assert abs(symmetric.comanv[1]) < 1e-4 * symmetric.comanv[0]
    assert abs(math.degrees(symmetric.cad)) == pytest.approx(ahead_deg, abs=0.05)
    # a slight excess on the left decides the side: turn right in every reading
    tilted = controller(two_column_map(LEFT, RIGHT, left_value=52.0), 0.0)
    assert tilted.cad < 0
    if reading != "negated_scaled":  # the opposite readings turn hard for an object ahead
        assert math.degrees(tilted.cad) < -0.9 * ahead_deg
    else:
        assert math.degrees(tilted.cad) > -3.0  # the reflected angle stays near 0


def test_unknown_reading_is_rejected():
    with pytest.raises(ValueError, match="cad_reading"):
        ControllerConfig(cad_reading="inverse")
