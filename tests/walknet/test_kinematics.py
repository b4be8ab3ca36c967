"""Leg kinematics of walknet against the robot model read from the one URDF."""

from __future__ import annotations

import numpy as np

from components.robot import model as robot_model
from components.walknet.controller import WalknetController, WalknetParameters
from components.walknet.kinematics import HexapodKinematics


def kinematics() -> HexapodKinematics:
    return HexapodKinematics.from_robot_model(robot_model.hector())


def test_forward_kinematics_matches_robot_model():
    kin = kinematics()
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(kin.lower, kin.upper)
        expected = robot_model.hector().forward_kinematics(q.reshape(-1))
        np.testing.assert_allclose(kin.forward(q), expected, atol=1e-12)


def test_inverse_forward_round_trip_over_the_stepping_workspace():
    """Any point within half a step (0.08 m) of a stance centre, from 4 cm below to 8 cm above
    the stance height, is reachable and IK -> FK returns it."""
    controller = WalknetController(WalknetParameters(), robot_model.hector())
    kin = controller.kin
    rng = np.random.default_rng(4)
    for _ in range(500):
        radius = rng.uniform(0.0, 0.08, 6)
        angle = rng.uniform(0.0, 2 * np.pi, 6)
        dz = rng.uniform(-0.04, 0.08, 6)
        offset = np.stack((radius * np.cos(angle), radius * np.sin(angle), dz), axis=1)
        target = controller.center + offset
        q, reachable = kin.inverse(target)
        assert reachable.all()
        np.testing.assert_allclose(kin.forward(q), target, atol=1e-10)


def test_inverse_picks_the_standing_branch():
    model = robot_model.hector()
    q, reachable = kinematics().inverse(model.standing_foot_targets())
    assert reachable.all()
    np.testing.assert_allclose(q.reshape(-1), model.standing_posture(), atol=1e-8)


def test_unreachable_target_is_flagged_and_clipped():
    kin = kinematics()
    target = robot_model.hector().standing_foot_targets()
    target[0, 2] -= 1.0  # 1 m further down than the leg is long
    q, reachable = kin.inverse(target)
    assert not reachable[0] and reachable[1:].all()
    assert np.all(q >= kin.lower) and np.all(q <= kin.upper)
