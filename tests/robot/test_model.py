"""robot_model (pure numpy URDF reader) against DART's kinematics of the same URDF."""

from __future__ import annotations

import numpy as np
import pytest

from components.robot import model as rm

dart = pytest.importorskip("dartpy")


@pytest.fixture(scope="module")
def skeleton():
    loader = dart.utils.DartLoader()
    skel = loader.parseSkeleton(str(rm.URDF_PATH.resolve()))
    assert skel is not None
    return skel


def test_joint_names_order() -> None:
    assert rm.JOINT_NAMES[:4] == ("L1_alpha", "L1_beta", "L1_gamma", "R1_alpha")
    assert rm.JOINT_NAMES[-1] == "R3_gamma"
    assert len(rm.JOINT_NAMES) == 18 == len(set(rm.JOINT_NAMES))


def test_forward_kinematics_matches_dart(skeleton) -> None:
    model = rm.hector()
    body = skeleton.getBodyNode("body")
    index = [skeleton.getDof(name).getIndexInSkeleton() for name in rm.JOINT_NAMES]
    rng = np.random.default_rng(3)
    lower, upper = model.lower, model.upper
    for _ in range(20):
        q = rng.uniform(lower, upper)
        positions = np.zeros(skeleton.getNumDofs())
        positions[:6] = rng.normal(size=6)  # arbitrary floating base: FK is relative to body
        positions[index] = q
        skeleton.setPositions(positions)
        body_inverse = np.linalg.inv(body.getWorldTransform().matrix())
        ours = model.forward_kinematics(q)
        for i, leg in enumerate(rm.LEG_NAMES):
            tibia = skeleton.getBodyNode(f"{leg}_tibia").getWorldTransform().matrix()
            foot_world = tibia @ np.append(model.leg(leg).foot, 1.0)
            theirs = (body_inverse @ foot_world)[:3]
            np.testing.assert_allclose(ours[i], theirs, atol=1e-9, rtol=0)
            np.testing.assert_allclose(
                rm.forward_kinematics(leg, q[3 * i : 3 * i + 3]), theirs, atol=1e-9, rtol=0
            )


def test_vectorised_forward_kinematics() -> None:
    model = rm.hector()
    rng = np.random.default_rng(4)
    q = rng.uniform(model.lower, model.upper, size=(5, 18))
    batch = model.forward_kinematics(q)
    assert batch.shape == (5, 6, 3)
    for k in range(5):
        np.testing.assert_allclose(batch[k], model.forward_kinematics(q[k]), atol=1e-12)


def test_standing_posture_geometry() -> None:
    """Standing: feet 0.2 m below the mounts, 0.243 m out to each side, symmetric angles."""
    model = rm.hector()
    q = model.standing_posture()
    feet = model.forward_kinematics(q)
    mounts = np.array([leg.mount for leg in model.legs])
    np.testing.assert_allclose(feet[:, 2], -0.2, atol=1e-9)
    np.testing.assert_allclose(np.abs(feet[:, 1] - mounts[:, 1]), 0.243, atol=1e-9)
    angles = q.reshape(6, 3)
    np.testing.assert_allclose(angles[0::2], angles[1::2], atol=1e-9)  # left == right
    assert np.all(np.abs(angles[:, 0]) < np.radians(20))  # alpha near its zero
    assert np.all((q > model.lower) & (q < model.upper))


def test_inverse_kinematics_round_trip() -> None:
    model = rm.hector()
    leg = model.leg("R3")
    q0 = np.array([0.2, -0.1, -1.9])
    np.testing.assert_allclose(leg.inverse_kinematics(leg.forward_kinematics(q0)), q0, atol=1e-7)
    with pytest.raises(ValueError, match="unreachable"):
        leg.inverse_kinematics(leg.mount + np.array([0.0, -2.0, 0.0]))
